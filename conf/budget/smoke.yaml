# Seconds: for tests and quick checks.
name: smoke
frames: 400
eval_every: 200
eval_episodes: 8
checkpoint_every: 200
max_seconds: 0
progress: false
