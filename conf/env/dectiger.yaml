# Dec-Tiger (docs/SPEC.md §2.8): finite horizon 3 by default (env.horizon, env.finite=false env.gamma=0.9).
# Options and defaults: DecTigerConfig in envs/explicit.py.
defaults:
  - /schema/env/dectiger@_here_
  - _self_
