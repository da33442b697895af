# @package _global_
# Claim C9 (docs/SPEC.md §4): advice exchanged falls as the communication cost rises (Hallway).
#   python experiments/run.py -m +experiment=c9_comm_cost hydra/launcher=joblib
#   python experiments/report.py outputs/multirun/<date>/<time>     (column "advice exchanged")
defaults:
  - override /algo: lectr
  - override /env: hallway

hydra:
  sweeper:
    params:
      algo.cost: 0.0,0.05,0.2,0.5,1.0,2.0
