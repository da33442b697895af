# Nuclear contamination with asynchronous macro-actions and continuous observations (docs/SPEC.md §2.10).
# Options and defaults: NuclearConfig in envs/nuclear.py (env.discretize=d: a d × d grid observation index).
defaults:
  - /schema/env/nuclear@_here_
  - _self_
