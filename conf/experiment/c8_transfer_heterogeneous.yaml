# @package _global_
# Claim C8 (docs/SPEC.md §4): teaching helps transfer and heterogeneous teams (Hallway). Each run compares LeCTR with no
# teaching, teacher-greedy and importance advising on the same 100 held-out sessions; the scenarios are
# conf/scenario/*.yaml (same: the default informed_peer; transfer: agent 1 pre-trained on a longer hallway, one
# fixed task); 3 meta-training seeds.
#   python experiments/run.py -m +experiment=c8_transfer_heterogeneous
#   python experiments/report.py outputs/multirun/<date>/<time> --methods
defaults:
  - /scenario: same
  - override /algo: lectr
  - override /env: hallway

threads: 1
algo:
  compare: [no_teaching, teacher_greedy, importance_advising]

hydra:
  sweeper:
    params:
      scenario: same,transfer,heterogeneous_learners,heterogeneous_actions
      seed: 0,1,2
