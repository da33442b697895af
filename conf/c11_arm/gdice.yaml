# @package _global_
# G-DICE on a d × d grid of the observations (thesis Fig. 4-4's discrete arm); the grid is set by gdice_d<d>.yaml.
defaults:
  - override /algo: gdice

algo:
  nodes: 6
  iterations: 100
  samples: 50
  elites: 5
  rollouts: 100
  final_rollouts: 20000
