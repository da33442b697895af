# @package _global_
# Every teaching baseline of SPEC.md §3.4 (and no teaching) on Hallway, Room and the repeated coordination game.
#   python experiments/run.py -m +experiment=teaching_baselines hydra/launcher=joblib
#   python experiments/report.py outputs/multirun/<date>/<time> --also advice_given comm_cost
defaults:
  - override /env: hallway
  - override /algo: no_teaching
  - override /budget: teaching

algo:
  learner:
    epsilon_frames: 8000   # exploration decays within the 10k-frame session

hydra:
  sweeper:
    params:
      algo: no_teaching,ask_important,ask_uncertain,early_advising,importance_advising,early_correcting,correct_important,q_teaching,adhoc_visit,adhoc_td
      env: hallway,room,repeated_game
      seed: range(10)
