# One teaching session per run (teaching baselines, SPEC.md §3.4): about 30 s per run on this machine.
name: teaching
frames: 20000
eval_every: 1000
eval_episodes: 100
checkpoint_every: 10000
max_seconds: 0
progress: true
