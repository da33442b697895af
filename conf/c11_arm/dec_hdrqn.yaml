# @package _global_
# Dec-HDRQN on the continuous observations, acting every time step (DecTL's extra arm; a robot's action counts
# only when its macro-action has ended).
defaults:
  - override /algo: dec_hdrqn

budget:
  frames: 30000
