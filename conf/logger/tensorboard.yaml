# TensorBoard event files under <run dir>/tensorboard/ (TorchRL's TensorboardLogger).
defaults:
  - /schema/logger@_here_
  - _self_

name: tensorboard
