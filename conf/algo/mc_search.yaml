# Monte Carlo search over finite-state controllers: G-DICE without updates, the baseline (docs/SPEC.md §3.8).
# Options and defaults: MCSearchConfig in algorithms/fsc/gdice.py.
defaults:
  - /schema/algo/mc_search@_here_
  - _self_
