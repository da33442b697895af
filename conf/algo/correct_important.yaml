# Teacher advises when I_T(s) >= threshold and the student's action differs (docs/SPEC.md §3.4).
# Options and defaults: ThresholdConfig in algorithms/teaching/baselines.py.
defaults:
  - /schema/algo/correct_important@_here_
  - _self_
