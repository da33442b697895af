# @package _global_
# G-DICE with 6-node controllers on a 3 × 3 grid of the observations.
defaults:
  - gdice

env:
  discretize: 3
