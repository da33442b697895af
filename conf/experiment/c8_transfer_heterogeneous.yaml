# @package _global_
# Claim C8 (docs/SPEC.md §4): teaching helps transfer and heterogeneous teams (Hallway). Each run compares LeCTR with no
# teaching on the same seeds; the scenarios are conf/scenario/*.yaml.
#   python experiments/run.py -m +experiment=c8_transfer_heterogeneous hydra/launcher=joblib
defaults:
  - /scenario: same
  - override /algo: lectr
  - override /env: hallway

hydra:
  sweeper:
    params:
      scenario: same,transfer,heterogeneous_learners,heterogeneous_actions
