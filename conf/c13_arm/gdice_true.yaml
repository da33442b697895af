# @package _global_
# G-DICE over the relief domain's discrete macro-observations, trained with the true perception model (the
# gdice_<model>.yaml arms set another): 2-node Mealy controllers (a macro-action per node and macro-observation; a
# first sweep found 6-node Moore controllers and α = 0.1 stuck at the idle policy, value 0, after 30 iterations).
defaults:
  - override /algo: gdice

env:
  perception: "true"
algo:
  controller: mealy
  nodes: 2
  iterations: 100
  samples: 100
  elites: 10
  alpha: 0.3
  rollouts: 50
  final_rollouts: 2000
