# @package _global_
# G-DICE with 6-node controllers on a 9 × 9 grid of the observations.
defaults:
  - gdice

env:
  discretize: 9
