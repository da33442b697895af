# @package _global_
# Claim C2 (docs/SPEC.md §4): concurrent sampling (CERTs) beats non-concurrent sampling on MAST (6×6, walls, n = 2).
# Seed-batched: both arms × 10 seeds are the 20 sessions of one job, one run directory each.
#   python experiments/run.py +experiment=c2_cert
#   python experiments/report.py outputs/<date>/<time> --metric eval_discounted_return
defaults:
  - override /env: mast
  - override /algo: dec_hdrqn
  - override /budget: paper

seeds: 10
env:
  grid: 6
algo:
  vary: {concurrent: [true, false]}
