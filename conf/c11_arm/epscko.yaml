# @package _global_
# EPSCKO with 6-node SK-FSA controllers on the continuous observations (thesis Fig. 4-4's continuous arm).
defaults:
  - override /algo: epscko

algo:
  nodes: 6
  iterations: 100
