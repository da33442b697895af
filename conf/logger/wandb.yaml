name: wandb
project: dectl
replay_episodes: 1
