# @package _global_
# Quadrotor team capture (docs/SPEC.md §2.7, docs/guides/quadrotor.md): Dec-HDRQN vs Dec-DRQN on a 3×3 waypoint
# lattice with 2 MuJoCo quadrotors, random macro-actions as the floor, 5 seeds each.
#   python experiments/run.py -m +experiment=quadrotor_capture hydra/launcher=joblib
#   python experiments/report.py outputs/multirun/<date>/<time>
defaults:
  - override /env: quadrotor
  - override /algo: dec_hdrqn

algo:
  num_envs: 32  # every arm steps 32 worlds at once (the learners' default; random's own default is 8)

env:
  n_agents: 2
  rows: 3
  cols: 3

budget:
  frames: 30000
  eval_every: 5000
  eval_episodes: 48
  checkpoint_every: 10000

hydra:
  sweeper:
    params:
      algo: random,dec_drqn,dec_hdrqn
      seed: range(5)
