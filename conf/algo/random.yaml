# Uniformly random actions.
name: random
num_envs: 8
