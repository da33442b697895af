# The health-aware multi-quadrotor disaster relief mission (docs/SPEC.md §2.11; DecTL's definition): a Dec-POSMDP
# with asynchronous macro-actions and perception-based macro-observations. Options and defaults: ReliefConfig in
# envs/relief.py (env.perception=true|hbni|ssbf|filtered, env.perception_model, env.health_observed, ...).
defaults:
  - /schema/env/relief@_here_
  - _self_
