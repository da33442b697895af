# A task family, one task drawn per episode and hidden from the agents (docs/SPEC.md §3.3): MAST on grids 3-6.
# Options and defaults: MultitaskConfig in envs/multitask.py (env.tasks, env.proportions).
#   python experiments/run.py algo=dec_hdrqn env=multitask          # simultaneous learning on every task
#   python experiments/run.py algo=distill env=multitask            # specialists, then distillation
defaults:
  - /schema/env/multitask@_here_
  - _self_

tasks:
  - {name: mast, grid: 3}
  - {name: mast, grid: 4}
  - {name: mast, grid: 5}
  - {name: mast, grid: 6}
