# MAST with the semantics of the public Dec-HDRQN reference implementation (torus grid, horizon 60), for
# like-for-like comparisons in experiments/bench.py train (SPEC.md §2.1).
name: mast
n_agents: 2
grid: 4
agent_noise: 0.1
flicker: 0.3
wrap: true
target_avoids_agents: false
capture_before_target_moves: true
one_hot: false
horizon: 60
gamma: 0.95
