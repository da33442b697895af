# Longer runs for reproducing the thesis's curves.
defaults:
  - /schema/budget@_here_
  - _self_

name: paper
frames: 1000000
eval_every: 10000
eval_episodes: 500
checkpoint_every: 50000
