# @package _global_
# Dec-Tiger over 3 steps with a free 6-node Moore graph (no tree given): the optimum 5.190812 is harder to find.
defaults:
  - override /env: dectiger
env:
  horizon: 3
algo:
  nodes: 6
  iterations: 200
  samples: 200
  elites: 20
  alpha: 0.1
