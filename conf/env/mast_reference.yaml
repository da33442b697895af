# MAST with the semantics of the public Dec-HDRQN reference implementation (torus grid, horizon 60), for
# like-for-like comparisons in experiments/bench.py train (docs/SPEC.md §2.1).
defaults:
  - /schema/env/mast@_here_
  - _self_

wrap: true
horizon: 60
