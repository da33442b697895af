# @package _global_
# C12 noise level "mild" (docs/SPEC.md §3.9): outputs favour the true class (mean 0.6, the rest even), concentration
# 4 for every class, no shift — every filter should converge.
env:
  train: {accuracy: 0.6, systematic: 0.0, concentration: 4.0}
