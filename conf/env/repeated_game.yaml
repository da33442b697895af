# Repeated two-agent matrix game (docs/SPEC.md §2.3): env.preset=coordination|climbing|penalty|custom.
# Options and defaults: RepeatedGameConfig in envs/repeated_game.py.
defaults:
  - /schema/env/repeated_game@_here_
  - _self_
