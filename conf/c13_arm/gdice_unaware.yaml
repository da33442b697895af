# @package _global_
# The health-unaware control: G-DICE with the HBNI-learned perception model, health hidden from the vehicles.
defaults:
  - gdice_true

env:
  perception: hbni
  health_observed: false
