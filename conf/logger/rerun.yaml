name: rerun
project: dectl
replay_episodes: 1
