# Teacher advises at every step until its budget is spent (docs/SPEC.md §3.4).
# Options and defaults: TeachingConfig in algorithms/teaching/baselines.py.
defaults:
  - /schema/algo/early_advising@_here_
  - _self_
