# @package _global_
# Dec-HDRQN trained with the HBNI-learned perception model.
defaults:
  - dec_hdrqn_true

env:
  perception: hbni
