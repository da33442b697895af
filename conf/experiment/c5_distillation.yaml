# @package _global_
# Claim C5 (docs/SPEC.md §4): the distilled multitask policy performs close to each task's specialist on every task
# and beats simultaneous learning. MAST with walls, n = 2, grids 3-6, 10 seeds (seed-batched).
#   python experiments/run.py -m +experiment=c5_distillation [hydra/launcher=joblib]
#   python experiments/report.py outputs/multirun/<date>/<time> --tasks
# Two jobs: algo=distill trains a Dec-HDRQN specialist per task (budget.frames / 4 frames each, in
# <job>/specialists/), then distils them (budget.frames student frames, 0.1 distillation updates each);
# algo=dec_hdrqn learns all tasks at once on the same total of frames (budget.frames).
defaults:
  - override /env: multitask
  - override /algo: distill
  - override /budget: default

seeds: 10

budget:
  frames: 200000
  eval_every: 10000
  eval_episodes: 200
  checkpoint_every: 50000

hydra:
  sweeper:
    params:
      algo: distill,dec_hdrqn
