# Any external PettingZoo ParallelEnv: env.factory=module:callable, env.kwargs={...}.
# Example: env.factory=envs:pettingzoo_env env.kwargs={name:hallway,length:4}
name: pettingzoo
factory: ???
kwargs: {}
horizon: 100
gamma: 0.99
adapter: dectl      # dectl: thin batched adapter; torchrl: TorchRL PettingZooWrapper + SerialEnv
parallel: false     # adapter=torchrl only: copies in worker processes
