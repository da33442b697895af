# Hallway game (docs/SPEC.md §2.4); horizon null = 2 * length.
# Options and defaults: HallwayConfig in envs/goal_games.py (env.length, env.jumpers=[1], ...).
defaults:
  - /schema/env/hallway@_here_
  - _self_
