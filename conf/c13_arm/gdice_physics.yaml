# @package _global_
# G-DICE with the HBNI-learned perception model on the physical layer (flights drawn from ones flown on the MuJoCo
# quadrotor); flown as deployed on the same layer.
defaults:
  - gdice_true

env:
  perception: hbni
  physics: quadrotor
