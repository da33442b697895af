# The same action for every agent at every step (algo.action): a control beside learners.
# Options and defaults: ConstantConfig in algorithms/random_policy.py.
defaults:
  - /schema/algo/constant@_here_
  - _self_
