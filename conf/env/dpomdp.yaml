# A Dec-POMDP of your own in the .dpomdp text format (docs/SPEC.md §2.8): env.path=<file>.
# Options and defaults: DpomdpConfig in envs/explicit.py.
defaults:
  - /schema/env/dpomdp@_here_
  - _self_
