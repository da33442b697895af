# Macro-action navigation among movable obstacles, DecTL's definition (docs/SPEC.md §2.9).
# Options and defaults: NamoConfig in envs/namo.py.
defaults:
  - /schema/env/namo@_here_
  - _self_
