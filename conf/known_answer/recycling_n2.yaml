# @package _global_
# The recycling robots with 2-node Moore controllers: the best such controller is worth 31.496063 (brute force).
defaults:
  - override /env: recycling
algo:
  nodes: 2
  iterations: 50
  samples: 200
  elites: 10
  alpha: 0.1
