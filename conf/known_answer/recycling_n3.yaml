# @package _global_
# The recycling robots with 3-node Moore controllers (G-DICE published 31.27 with 3 nodes; best known 31.93).
defaults:
  - override /env: recycling
algo:
  nodes: 3
  iterations: 150
  samples: 1000
  elites: 25
  alpha: 0.1
