# Teacher advises when I_T(s, â) >= threshold (docs/SPEC.md §3.4).
# Options and defaults: ThresholdConfig in algorithms/teaching/baselines.py.
defaults:
  - /schema/algo/importance_advising@_here_
  - _self_
