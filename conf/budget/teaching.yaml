# One teaching session per run (teaching baselines, docs/SPEC.md §3.4): about 15 s per run on this machine.
defaults:
  - /schema/budget@_here_
  - _self_

name: teaching
frames: 10000
eval_every: 500
eval_episodes: 100
checkpoint_every: 5000
