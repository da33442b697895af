# @package _global_
# Claim C11 (docs/SPEC.md §4; thesis Fig. 4-4): on the nuclear clean-up domain (§2.10), policies over the
# continuous observations (EPSCKO, §3.10) beat G-DICE on any d × d grid of them. Arms conf/c11_arm/*.yaml, each job
# seed-batched over 10 seeds: EPSCKO, G-DICE at d = 2 … 10, and Dec-HDRQN (DecTL's extra arm).
#   python experiments/run.py -m +experiment=c11_discretization hydra/launcher=joblib hydra.launcher.n_jobs=2
#   python experiments/report.py outputs/multirun/<date>/<time> --value value --metric eval_discounted_return --x env.discretize
#   python experiments/evaluate.py outputs/multirun/<date>/<time>/<job>/seed=0 --maps   # Figs 4-3, 4-5
defaults:
  - /c11_arm: epscko
  - override /env: nuclear

seeds: 10

hydra:
  sweeper:
    params:
      c11_arm: epscko,gdice_d2,gdice_d3,gdice_d4,gdice_d5,gdice_d6,gdice_d7,gdice_d8,gdice_d9,gdice_d10,dec_hdrqn
