# @package _global_
# The health-unaware control for Dec-HDRQN: the HBNI-learned perception model, health hidden.
defaults:
  - dec_hdrqn_true

env:
  perception: hbni
  health_observed: false
