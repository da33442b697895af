"""Teaching between learning agents (docs/SPEC.md §3.4–3.5).

* ``advising.py`` — the action-advising protocol: requests, answers in priority order, budgets, costs, accounting;
* ``heuristics.py`` — the heuristic advisers (ask important, early advising, Q-teaching, AdHoc, …);
* ``baselines.py`` — ``algo=<heuristic>``: task-level learners advising each other by one heuristic;
* ``lectr/`` — LeCTR: advising policies learned across sessions, meta-rewards and its two-phase procedure.

The task-level learners they train, and the ``Team`` interface they reach them through, are in
``algorithms/learners/``.
"""
