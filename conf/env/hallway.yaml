# Hallway game (SPEC.md §2.4); horizon null = 2 * length.
name: hallway
n_agents: 2
length: 6
horizon: null
gamma: 0.95
jumpers: []     # agents with a fourth action, jump +2 cells (heterogeneous action spaces)
