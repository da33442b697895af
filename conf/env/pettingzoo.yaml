# Any external PettingZoo ParallelEnv: env.factory=module:callable, env.kwargs={...}.
# Example: env.factory=envs:pettingzoo_env env.kwargs={name:hallway,length:4}
name: pettingzoo
factory: ???
kwargs: {}
horizon: 100
gamma: 0.99
parallel: false
