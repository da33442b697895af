# Dec-HDRQN: hysteretic recurrent Q-learners with CERTs (docs/SPEC.md §3.1-3.2).
# Options and defaults: DecHDRQNConfig in algorithms/recurrent/dec_hdrqn.py (e.g. algo.beta=0.2,
# algo.concurrent=false, algo.burn_in=4, algo.backward=autograd).
defaults:
  - /schema/algo/dec_hdrqn@_here_
  - _self_
