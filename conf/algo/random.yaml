# Uniformly random actions over each agent's own action set.
# Options and defaults: RandomConfig in algorithms/random_policy.py.
defaults:
  - /schema/algo/random@_here_
  - _self_
