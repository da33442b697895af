# One teaching session per run (teaching baselines, SPEC.md §3.4): about 15 s per run on this machine.
name: teaching
frames: 10000
eval_every: 500
eval_episodes: 100
checkpoint_every: 5000
max_seconds: 0
progress: true
