# Independent tabular Q-learning, hysteretic when beta < 1 (docs/SPEC.md §3.4).
# Options and defaults: TabularQConfig in algorithms/tabular/iql.py.
defaults:
  - /schema/algo/iql@_here_
  - _self_
