# @package _global_
# Claim K1 (docs/SPEC.md §4): G-DICE and DICE reach the known optima of Dec-Tiger and the recycling robots, with
# exact evaluation; the cases are conf/known_answer/*.yaml, each job seed-batched over 10 seeds.
#   python experiments/run.py -m +experiment=gdice_known_answers
#   python experiments/report.py outputs/multirun/<date>/<time> --metric best
defaults:
  - /known_answer: tiger_h2
  - override /algo: gdice

seeds: 10
hydra:
  sweeper:
    params:
      known_answer: tiger_h2,tiger_h3_tree,tiger_h3_graph,recycling_n2,recycling_n3
