# @package _global_
# Claim C3's annealed arm: β moves linearly from 0.2 to 1 over the first half of the paper budget (optimistic
# early, unbiased late, as the thesis's public reference anneals it), 10 seeds in one job (MAST 6×6, walls, n = 2).
#   python experiments/run.py +experiment=c3_beta_schedule [budget.frames=F algo.beta_frames=F/2]
defaults:
  - override /env: mast
  - override /algo: dec_hdrqn
  - override /budget: paper

seeds: 10
env:
  grid: 6
algo:
  beta: 0.2
  beta_end: 1.0
  beta_frames: 500000
