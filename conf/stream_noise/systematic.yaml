# @package _global_
# C12 noise level "systematic" (docs/SPEC.md §3.9): class m's outputs put 0.3 on m and 0.56 on m+1 (systematic
# confusion: the mean output's largest entry is the wrong class), concentration 4, no shift — noise-agnostic filters
# (majority vote, SSBF) converge to the wrong class.
env:
  train: {accuracy: 0.3, systematic: 0.8, concentration: 4.0}
