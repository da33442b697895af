# @package _global_
# Every teaching baseline of docs/SPEC.md §3.4 (and no teaching) on Hallway, Room and the repeated coordination game.
# Each run trains 10 independent sessions (teams from scratch) at once; report.py counts each as a sample.
#   python experiments/run.py -m +experiment=teaching_baselines hydra/launcher=joblib
#   python experiments/report.py outputs/multirun/<date>/<time> --also advice_given comm_cost
defaults:
  - override /env: hallway
  - override /algo: no_teaching
  - override /budget: teaching

budget:
  frames: 100000           # 10 sessions x 10,000 steps
  eval_every: 5000         # every 500 steps of each session
  checkpoint_every: 50000

algo:
  sessions: 10
  learner:
    epsilon_frames: 8000   # exploration decays within the 10k-frame session

hydra:
  sweeper:
    params:
      algo: no_teaching,ask_important,ask_uncertain,early_advising,importance_advising,early_correcting,correct_important,q_teaching,adhoc_visit,adhoc_td
      env: hallway,room,repeated_game
