# Multitask policy distillation (docs/SPEC.md §3.3): specialists per task, then one multitask team. Needs env=multitask.
# Options and defaults: DistillConfig in algorithms/distillation/distill.py (e.g. algo.temperature=0.01,
# algo.loss=nll, algo.specialists=[dir,...], algo.specialist_frames=60000, algo.specialist.beta=0.2).
defaults:
  - /schema/algo/distill@_here_
  - _self_
