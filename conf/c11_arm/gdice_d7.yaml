# @package _global_
# G-DICE with 6-node controllers on a 7 × 7 grid of the observations.
defaults:
  - gdice

env:
  discretize: 7
