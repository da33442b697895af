# Teacher advises when the student's intended action differs from its own (SPEC.md §3.4).
defaults:
  - no_teaching
  - _self_

name: early_correcting
