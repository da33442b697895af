# @package _global_
# Claim C3 (docs/SPEC.md §4): performance is sensitive to the hysteresis β; an intermediate β is best.
#   python experiments/run.py -m +experiment=c3_beta
defaults:
  - override /env: mast
  - override /algo: dec_hdrqn
  - override /budget: paper

hydra:
  sweeper:
    params:
      algo.beta: 0.1,0.2,0.4,0.6,0.8,1.0
      seed: range(10)
