# @package _global_
# Dec-HDRQN on the same domain, acting every time step (a vehicle's action counts only when its macro-action has
# ended), trained with the true perception model (the dec_hdrqn_<model>.yaml arms set another).
defaults:
  - override /algo: dec_hdrqn

env:
  perception: "true"
budget:
  frames: 20000
