# Teacher advises at every step until its budget is spent (SPEC.md §3.4).
defaults:
  - no_teaching
  - _self_

name: early_advising
