# Room game (docs/SPEC.md §2.5); horizon null = 2 * (width + height).
# Options and defaults: RoomConfig in envs/goal_games.py.
defaults:
  - /schema/env/room@_here_
  - _self_
