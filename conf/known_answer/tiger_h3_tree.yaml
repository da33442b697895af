# @package _global_
# Dec-Tiger over 3 steps, cross-entropy over the 7-node policy tree: the optimum is 5.190812.
defaults:
  - override /env: dectiger
env:
  horizon: 3
algo:
  structure: tree
  iterations: 50
  samples: 100
  elites: 10
  alpha: 0.2
