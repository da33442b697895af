# Student asks when I_S(s, â) > threshold (SPEC.md §3.4; algorithms/heuristics.py).
defaults:
  - no_teaching
  - _self_

name: ask_important
threshold: 0.05     # importance threshold k
