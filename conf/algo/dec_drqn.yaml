# Dec-DRQN: Dec-HDRQN with beta = 1 (docs/SPEC.md §3.1-3.2).
# Options and defaults: DecDRQNConfig in algorithms/recurrent/dec_hdrqn.py.
defaults:
  - /schema/algo/dec_drqn@_here_
  - _self_
