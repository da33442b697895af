# @package _global_
# Dec-HDRQN trained with the SSBF-learned perception model.
defaults:
  - dec_hdrqn_true

env:
  perception: ssbf
