"""Tabular learners (docs/SPEC.md §1, §3.5): one table per agent over its own discrete observations.

* ``learners.py`` — the tabular task-level learners (``act``, ``q_values``, ``update``, ``reset``) batched over
  independent sessions: tabular Q-learning (optionally hysteretic) and a tabular actor-critic;
* ``team.py`` — their team, one learner per agent (the ``Team`` of ``algorithms/learners/team.py``);
* ``iql.py`` — ``algo=iql``: a team of independent tabular Q-learners trained by the standard loop.
"""
