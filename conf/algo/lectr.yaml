# LeCTR: learning when and what to advise (docs/SPEC.md §3.5). The main job:
#   python experiments/run.py algo=lectr env=hallway
# Options and defaults: LectrConfig in algorithms/teaching/lectr/policies.py. Lengths are LeCTR's own
# (sessions, rounds, session_frames, test_frames): the budget group is not used except budget.progress.
defaults:
  - /schema/algo/lectr@_here_
  - _self_
