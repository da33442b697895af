"""The task-level learners that the teaching algorithms train (docs/SPEC.md §3.4–3.5), whatever their kind.

* ``task_learner.py`` — :class:`~algorithms.learners.task_learner.TaskLearner`: one agent's member of a team,
  batched over independent sessions (its observation and action counts, the visit counts and |δ| averages the AdHoc
  advisers read);
* ``team.py`` — the :class:`~algorithms.learners.team.Team` protocol through which the advising protocol, the
  heuristics, LeCTR and the teaching algorithms reach a team;
* ``kinds.py`` — the registry of learner kinds (``LEARNERS``), their options (``LearnerConfig``, ``DrqnConfig``)
  and ``make_team``.

The kinds themselves live with their family: the tabular learners and their team in ``algorithms/tabular/``, the deep
recurrent team in ``algorithms/recurrent/task_learners.py``.
"""
