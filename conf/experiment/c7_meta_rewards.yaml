# @package _global_
# Claim C7 (docs/SPEC.md §4): VEG is the best of the meta-rewards (Hallway).
#   python experiments/run.py -m +experiment=c7_meta_rewards hydra/launcher=joblib
#   python experiments/report.py outputs/multirun/<date>/<time>
defaults:
  - override /algo: lectr
  - override /env: hallway

hydra:
  sweeper:
    params:
      algo.meta_reward: veg,jvg,qtr,tdg
