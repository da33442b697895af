# A first real run on this machine (about a minute for tabular learners).
name: default
frames: 60000
eval_every: 2000
eval_episodes: 200
checkpoint_every: 10000
max_seconds: 0
progress: true
