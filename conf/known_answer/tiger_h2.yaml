# @package _global_
# Dec-Tiger over 2 steps: the optimum is −4 (both listen twice); 2-node Moore controllers, exact evaluation.
defaults:
  - override /env: dectiger
env:
  horizon: 2
algo:
  nodes: 2
  iterations: 30
  samples: 100
  elites: 10
  alpha: 0.2
