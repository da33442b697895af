# @package _global_
# C12 domain shift "blur" (docs/SPEC.md §3.9): trained where classes differ in confidence (concentrations 12, 4,
# 1.5; mean 0.6 on the true class), tested after a loss of confidence (every concentration × 0.25, and each object's
# own factor exp(0.5·ε)) — the mean outputs keep their shape.
env:
  train: {accuracy: 0.6, systematic: 0.0, concentration: [12.0, 4.0, 1.5]}
  shift: true
  test: {accuracy: 0.6, systematic: 0.0, concentration: [3.0, 1.0, 0.375], spread: 0.5}
