"""LeCTR — learning to coordinate and teach (docs/SPEC.md §3.5).

* ``config.py`` — ``algo=lectr``'s options;
* ``policies.py`` — the advising policies: per-agent student and teacher actors and the centralized critic;
* ``meta_rewards.py`` — VEG, JVG, QTR and TDG (``META_REWARDS``): how much a step's (advised) experience taught the
  students;
* ``sessions.py`` — a batch of independent teaching sessions: fresh task-level learners, the advising protocol and
  one environment slot each;
* ``procedure.py`` — the two phases of a run, meta-training then meta-testing, on the runtime's services.
"""
