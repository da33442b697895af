# Independent tabular Q-learning (hysteretic when beta < 1); see algorithms/tabular_q.py.
name: iql
num_envs: 1
sessions: 1
lr: 0.1
beta: 1.0
epsilon_start: 1.0
epsilon_end: 0.05
epsilon_frames: 18000
init_q: 0.0
