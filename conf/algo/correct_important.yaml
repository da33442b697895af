# Teacher advises when I_T(s) >= threshold and the student's action differs (SPEC.md §3.4).
defaults:
  - no_teaching
  - _self_

name: correct_important
threshold: 0.05     # importance threshold k
