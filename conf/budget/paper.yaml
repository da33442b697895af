# Longer runs for reproducing the thesis's curves.
name: paper
frames: 1000000
eval_every: 10000
eval_episodes: 500
checkpoint_every: 50000
max_seconds: 0
progress: true
