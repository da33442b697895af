# A first real run on this machine (about a minute for tabular learners).
# Options and defaults: BudgetConfig in runtime/config.py.
defaults:
  - /schema/budget@_here_
  - _self_
