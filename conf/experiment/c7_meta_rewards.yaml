# @package _global_
# Claim C7 (docs/SPEC.md §4): which meta-reward teaches best — VEG, JVG, QTR, TDG and the signed value gain SVG —
# in the main job's scenario (Hallway, informed_peer, shared sampling), 3 meta-training seeds, 100 held-out sessions.
#   python experiments/run.py -m +experiment=c7_meta_rewards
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
      algo.meta_reward: veg,jvg,qtr,tdg,svg
      seed: 0,1,2
