name: tensorboard
project: dectl
replay_episodes: 1
