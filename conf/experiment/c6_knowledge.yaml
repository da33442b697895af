# @package _global_
# Claim C6, by scenario (docs/SPEC.md §4, §3.5): where learned teaching beats the heuristics — knowledge that differs
# (informed_peer, split_knowledge) or not (fresh), with and without shared sampling (Hallway), 3 meta-training seeds,
# 100 held-out sessions each.
#   python experiments/run.py -m +experiment=c6_knowledge
#   python experiments/report.py outputs/multirun/<date>/<time> --methods
defaults:
  - /scenario: informed_peer
  - override /algo: lectr
  - override /env: hallway

threads: 1
algo:
  compare: [no_teaching, fixed_advice, teacher_greedy, random_advice, importance_advising, q_teaching]

hydra:
  sweeper:
    params:
      scenario: informed_peer,split_knowledge,fresh
      algo.shared_sampling: true,false
      seed: 0,1,2
