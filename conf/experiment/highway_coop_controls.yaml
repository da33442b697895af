# @package _global_
# The controls of highway_coop (see there): the same domain and evaluation, a short budget (nothing is learned).
defaults:
  - override /env: intersection
  - override /algo: random

env:
  n_agents: 2
  num_workers: 2

budget:
  frames: 800
  eval_every: 400
  eval_episodes: 40
  checkpoint_every: 800

threads: 1

hydra:
  sweeper:
    params:
      seed: range(4)
