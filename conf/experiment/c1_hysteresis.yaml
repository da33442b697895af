# @package _global_
# Claim C1 (docs/SPEC.md §4): Dec-HDRQN learns MAST where Dec-DRQN fails or is slower; the gap grows with grid size.
# Seed-batched: each (learner, grid) job trains its 10 seeds in one process, one run directory per seed.
#   python experiments/run.py -m +experiment=c1_hysteresis [hydra/launcher=joblib]
#   python experiments/report.py outputs/multirun/<date>/<time> --metric eval_discounted_return
# The wider C1 grid (walls and torus, grids 3-8, n = 2 and 3): +experiment=c1_grids.
defaults:
  - override /env: mast
  - override /algo: dec_hdrqn
  - override /budget: paper

seeds: 10

hydra:
  sweeper:
    params:
      algo: dec_drqn,dec_hdrqn
      env.grid: 3,4,5,6
