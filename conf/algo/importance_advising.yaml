# Teacher advises when I_T(s, â) >= threshold (SPEC.md §3.4).
defaults:
  - no_teaching
  - _self_

name: importance_advising
threshold: 0.05     # importance threshold k
