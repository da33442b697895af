# Independent task-level learners, no advising (docs/SPEC.md §3.4).
# Options and defaults: TeachingConfig in algorithms/teaching/baselines.py (sessions, budget, cost, team) and
# LearnerConfig in algorithms/tabular/learners.py (algo.learner.kind=q|hysteretic_q|actor_critic, ...).
defaults:
  - /schema/algo/no_teaching@_here_
  - _self_
