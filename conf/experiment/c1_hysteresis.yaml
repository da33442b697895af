# @package _global_
# Claim C1 (docs/SPEC.md §4): Dec-HDRQN learns MAST where Dec-DRQN fails or is slower; the gap grows with grid size.
#   python experiments/run.py -m +experiment=c1_hysteresis [hydra/launcher=joblib]
#   python experiments/report.py outputs/multirun/<date>/<time> --metric eval_discounted_return
defaults:
  - override /env: mast
  - override /algo: dec_hdrqn
  - override /budget: paper

hydra:
  sweeper:
    params:
      algo: dec_drqn,dec_hdrqn
      env.grid: 3,4,5,6
      seed: range(10)
