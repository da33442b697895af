# @package _global_
# Claim C1 (docs/SPEC.md §4), seed-batched: Dec-HDRQN (β = 0.4) and Dec-DRQN (β = 1) × 10 seeds as the 20 sessions
# of one job per (domain, grid, team size): walls (mast) and torus (mast_reference), grids 3-8, n = 2 and 3.
#   python experiments/run.py -m +experiment=c1_grids [budget.frames=20000]
#   python experiments/report.py outputs/multirun/<date>/<time> --metric eval_discounted_return
defaults:
  - override /env: mast
  - override /algo: dec_hdrqn
  - override /budget: paper

seeds: 10
algo:
  vary: {beta: [0.4, 1.0]}

hydra:
  sweeper:
    params:
      env: mast,mast_reference
      env.grid: 3,4,5,6,7,8
      env.n_agents: 2,3
