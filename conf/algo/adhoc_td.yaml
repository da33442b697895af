# AdHocTD (Silva et al. 2017): confidence from visits and recent TD errors (docs/SPEC.md §3.4).
# Options and defaults: AdHocConfig in algorithms/teaching/baselines.py.
defaults:
  - /schema/algo/adhoc_td@_here_
  - _self_
