# <run dir>/run.rrd: training scalars and replays of the first logger.replay_episodes evaluation episodes.
defaults:
  - /schema/logger@_here_
  - _self_

name: rerun
