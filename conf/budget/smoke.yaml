# Seconds: for tests and quick checks.
defaults:
  - /schema/budget@_here_
  - _self_

name: smoke
frames: 400
eval_every: 200
eval_episodes: 8
checkpoint_every: 200
progress: false
