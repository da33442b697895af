# G-DICE: cross-entropy search over finite-state controllers (docs/SPEC.md §3.8).
# Options and defaults: GDiceConfig in algorithms/fsc/gdice.py (algo.nodes, algo.alpha, algo.inject=maxent, ...).
defaults:
  - /schema/algo/gdice@_here_
  - _self_
