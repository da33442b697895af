"""Tabular learners (docs/SPEC.md §1, §3.5): one table per agent over its own discrete observations.

* ``learners.py`` — the task-level learner interface (``act``, ``q_values``, ``update``, ``reset``) batched over
  independent sessions, with tabular Q-learning (optionally hysteretic) and a tabular actor-critic;
* ``iql.py`` — ``algo=iql``: a team of independent tabular Q-learners trained by the standard loop.
"""
