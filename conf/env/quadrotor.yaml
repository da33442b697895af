# MuJoCo quadrotor team capturing a moving ground target with macro-actions (docs/SPEC.md §2.7).
# Options and defaults: QuadrotorConfig in envs/quadrotor/env.py (env.n_agents, env.rows, env.cols, env.spacing, ...;
# env.detector=noisy|ssbf|hbni picks the target detector, docs/SPEC.md §3.9).
defaults:
  - /schema/env/quadrotor@_here_
  - _self_
