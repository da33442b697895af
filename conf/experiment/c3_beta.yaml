# @package _global_
# Claim C3 (docs/SPEC.md §4): performance is sensitive to the hysteresis β; an intermediate β is best (MAST 6×6,
# walls, n = 2). Seed-batched: the six β × 10 seeds are the 60 sessions of one job, one run directory each.
#   python experiments/run.py +experiment=c3_beta
#   python experiments/report.py outputs/<date>/<time> --metric eval_discounted_return
# The annealed arm (β moving up to 1 during training): +experiment=c3_beta_schedule.
defaults:
  - override /env: mast
  - override /algo: dec_hdrqn
  - override /budget: paper

seeds: 10
env:
  grid: 6
algo:
  vary: {beta: [0.1, 0.2, 0.4, 0.6, 0.8, 1.0]}
