# @package _global_
# G-DICE with 6-node Moore controllers over the relief domain's discrete macro-observations (trained with the true
# perception model; the gdice_<model>.yaml arms set another).
defaults:
  - override /algo: gdice

env:
  perception: "true"
algo:
  nodes: 6
  iterations: 100
  samples: 50
  elites: 5
  rollouts: 100
  final_rollouts: 2000
