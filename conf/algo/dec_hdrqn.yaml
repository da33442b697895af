# Dec-HDRQN: hysteretic recurrent Q-learners with CERTs (SPEC.md §3.1-3.2); see algorithms/dec_hdrqn.py.
name: dec_hdrqn
num_envs: 32
lr: 0.001
beta: 0.4
beta_end: null
beta_frames: 100000
epsilon_start: 1.0
epsilon_end: 0.1
epsilon_frames: 20000
trace_length: 4
burn_in: 0              # stored-state burn-in steps before each trace (0 = zero start, as the thesis)
batch_size: 32
buffer_episodes: 2000
warmup_episodes: 32
updates_per_frame: 0.25
target_update_every: 200
grad_clip: 10.0
share_params: false
concurrent: true
