# @package _global_
# G-DICE trained with the SSBF-learned perception model (a survey's report drawn from its likelihood table).
defaults:
  - gdice_true

env:
  perception: ssbf
