# Teacher learns when to advise, rewarded I_T(s, â) - threshold (SPEC.md §3.4).
defaults:
  - no_teaching
  - _self_

name: q_teaching
threshold: 0.0      # k: reward I_T(s, â) - k when advising
teach_lr: 0.1
teach_epsilon: 0.1
