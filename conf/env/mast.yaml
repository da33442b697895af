# Multiagent single-target capture (SPEC.md §2.1).
name: mast
n_agents: 2
grid: 4
agent_noise: 0.1
flicker: 0.3
wrap: false
target_avoids_agents: false
capture_before_target_moves: true
one_hot: false
horizon: 50
gamma: 0.95
