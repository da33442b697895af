# The recycling robots (docs/SPEC.md §2.8): infinite horizon, γ = 0.9.
# Options and defaults: RecyclingConfig in envs/explicit.py.
defaults:
  - /schema/env/recycling@_here_
  - _self_
