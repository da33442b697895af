# EPSCKO: SK-FSA controllers over continuous observations, learned by weighted kernel logistic regression
# (docs/SPEC.md §3.10). Options and defaults: EpsckoConfig in algorithms/fsc/epscko.py.
defaults:
  - /schema/algo/epscko@_here_
  - _self_
