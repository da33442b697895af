# @package _global_
# Claim C9 (docs/SPEC.md §4): advice exchanged falls as the communication cost rises (Hallway, the main job's
# scenario), 3 meta-training seeds, 100 held-out sessions.
#   python experiments/run.py -m +experiment=c9_comm_cost
#   python experiments/report.py outputs/multirun/<date>/<time> --methods
defaults:
  - override /algo: lectr
  - override /env: hallway

threads: 1
algo:
  compare: [no_teaching, teacher_greedy, importance_advising]

hydra:
  sweeper:
    params:
      algo.cost: 0.0,0.2,1.0
      seed: 0,1,2
