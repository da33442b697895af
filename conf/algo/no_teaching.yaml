# Independent task-level learners, no advising (SPEC.md §3.4); the base of every teaching baseline below it.
# See algorithms/teaching.py (sessions, budget, cost) and algorithms/learners.py (learner).
name: no_teaching
sessions: 1          # independent teams trained at once, one episode stream each
learner:
  kind: q            # q | hysteretic_q | actor_critic (for every agent unless team lists them)
  lr: 0.1
  beta: 0.2          # hysteretic_q only
  epsilon_start: 1.0
  epsilon_end: 0.05
  epsilon_frames: 18000
  actor_lr: 0.1      # actor_critic only
  td_ema: 0.1
team: []             # per-agent kinds, e.g. [q, actor_critic]
budget: 1000         # advice each agent may give per session (null = unlimited)
cost: 0.0            # communication cost per advice
priority: null       # teammates' answering order (null: i+1, i+2, ...)
share_intended: true
obs_map: null
