# Teacher learns when to advise, rewarded I_T(s, â) - threshold (docs/SPEC.md §3.4).
# Options and defaults: QTeachingConfig in algorithms/teaching/baselines.py.
defaults:
  - /schema/algo/q_teaching@_here_
  - _self_
