# Room game (SPEC.md §2.5); horizon null = 2 * (width + height).
name: room
n_agents: 2
width: 5
height: 5
horizon: null
gamma: 0.95
