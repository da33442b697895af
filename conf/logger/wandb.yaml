# Weights & Biases in offline mode under <run dir>/wandb/ (nothing leaves the machine); logger.project names it.
defaults:
  - /schema/logger@_here_
  - _self_

name: wandb
