# @package _global_
# Claim C4 (docs/SPEC.md §4): agents specialize on targets in MAMT (n=2, k=2). Every evaluation also logs
# eval_specialization (envs/evaluation.py: 1 = each agent always covers the same target, 0 = no preference).
#   python experiments/run.py -m +experiment=c4_specialization
#   python experiments/report.py outputs/multirun/<date>/<time> --also eval_specialization
defaults:
  - override /env: mamt
  - override /algo: dec_hdrqn
  - override /budget: paper

hydra:
  sweeper:
    params:
      seed: range(10)
