# Repeated two-agent matrix game (SPEC.md §2.3): preset coordination | climbing | penalty | custom.
name: repeated_game
preset: coordination
payoff: null
penalty_k: -10.0
n_agents: 2
gamma: 0.95
