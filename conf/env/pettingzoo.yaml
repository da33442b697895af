# Any external PettingZoo ParallelEnv (docs/SPEC.md §2.6): env.factory=module:callable, +env.kwargs.KEY=VALUE.
# Example: env.factory=envs:pettingzoo_env +env.kwargs.name=hallway +env.kwargs.length=4
# Options and defaults: PettingZooConfig in envs/pettingzoo_view.py (adapter: dectl | torchrl).
defaults:
  - /schema/env/pettingzoo@_here_
  - _self_
