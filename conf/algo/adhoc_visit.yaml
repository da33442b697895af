# AdHocVisit (Silva et al. 2017): ask/give probabilities from visit counts (docs/SPEC.md §3.4).
# Options and defaults: AdHocConfig in algorithms/teaching/baselines.py.
defaults:
  - /schema/algo/adhoc_visit@_here_
  - _self_
