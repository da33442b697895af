name: csv
project: dectl
replay_episodes: 1
