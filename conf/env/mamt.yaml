# Multiagent multi-target capture (docs/SPEC.md §2.2).
# Options and defaults: MamtConfig in envs/capture.py (env.n_targets: default n_agents).
defaults:
  - /schema/env/mamt@_here_
  - _self_
