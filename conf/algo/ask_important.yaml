# Student asks when I_S(s, â) > threshold (docs/SPEC.md §3.4; algorithms/teaching/heuristics.py).
# Options and defaults: ThresholdConfig in algorithms/teaching/baselines.py.
defaults:
  - /schema/algo/ask_important@_here_
  - _self_
