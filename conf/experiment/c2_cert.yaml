# @package _global_
# Claim C2 (docs/SPEC.md §4): concurrent sampling (CERTs) beats non-concurrent sampling on MAST.
#   python experiments/run.py -m +experiment=c2_cert
defaults:
  - override /env: mast
  - override /algo: dec_hdrqn
  - override /budget: paper

hydra:
  sweeper:
    params:
      algo.concurrent: true,false
      seed: range(10)
