# metrics.csv only (it is always written). Options and defaults: LoggerConfig in runtime/loggers.py.
defaults:
  - /schema/logger@_here_
  - _self_
