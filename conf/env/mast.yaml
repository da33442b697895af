# Multiagent single-target capture (docs/SPEC.md §2.1).
# Options and defaults: MastConfig in envs/capture.py (env.grid, env.n_agents, env.wrap, ...).
defaults:
  - /schema/env/mast@_here_
  - _self_
