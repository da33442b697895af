# @package _global_
# Claim C10 (docs/SPEC.md §4; thesis Fig. 4-2): maximal entropy injection accelerates G-DICE. NAMO (docs/SPEC.md
# §2.9, DecTL's definition), 5-node Mealy controllers, 50 controllers × 1,000 rollouts per iteration, 200 iterations,
# N_b = 5; the arms are conf/gdice_arm/*.yaml, each job seed-batched over 10 seeds.
#   python experiments/run.py -m +experiment=c10_entropy_injection hydra/launcher=joblib hydra.launcher.n_jobs=2
#   python experiments/report.py outputs/multirun/<date>/<time> --metric iteration_best --reach 0.95
defaults:
  - /gdice_arm: maxent
  - override /algo: gdice
  - override /env: namo

seeds: 10
algo:
  nodes: 5
  controller: mealy
  iterations: 200
  samples: 50
  elites: 5
  rollouts: 1000
  checkpoint_every: 20

hydra:
  sweeper:
    params:
      gdice_arm: fixed_0.5,fixed_0.15,dynamic,linear_noise,maxent
