# Teacher advises when the student's intended action differs from its own (docs/SPEC.md §3.4).
# Options and defaults: TeachingConfig in algorithms/teaching/baselines.py.
defaults:
  - /schema/algo/early_correcting@_here_
  - _self_
