# @package _global_
# G-DICE trained with the HBNI-learned perception model (a survey's report drawn from its likelihood table).
defaults:
  - gdice_true

env:
  perception: hbni
