# @package _global_
# Cooperative driving (docs/SPEC.md §2.6, docs/guides/driving.md): Dec-HDRQN vs Dec-DRQN with 2 cars crossing
# highway-env's intersection among traffic, 4 seeds each. The controls — random actions, always IDLE and always
# FASTER (algo=constant algo.action=1,2) — come from highway_coop_controls, written into the same sweep directory:
#   python experiments/run.py -m +experiment=highway_coop hydra.sweep.dir=outputs/highway_coop
#   python experiments/run.py -m +experiment=highway_coop_controls algo=random hydra.sweep.dir=outputs/highway_coop \
#       hydra.sweep.subdir=random_${hydra:job.num}
#   python experiments/run.py -m +experiment=highway_coop_controls algo=constant algo.action=1,2 \
#       hydra.sweep.dir=outputs/highway_coop hydra.sweep.subdir=constant_${hydra:job.num}
#   python experiments/report.py outputs/highway_coop --also eval_success eval_crashed
defaults:
  - override /env: intersection
  - override /algo: dec_hdrqn

algo:
  num_envs: 8
  epsilon_frames: 4000
  warmup_episodes: 16

env:
  n_agents: 2
  num_workers: 2

budget:
  frames: 8000
  eval_every: 2000
  eval_episodes: 40
  checkpoint_every: 2000

threads: 1

hydra:
  sweeper:
    params:
      algo: dec_drqn,dec_hdrqn
      seed: range(4)
