"""Recurrent value learners (docs/SPEC.md §3.1–3.2): Dec-DRQN and Dec-HDRQN.

* ``network.py`` — per-agent recurrent Q-networks stacked along the agent dimension (written-out backward pass, and
  a plain-autograd twin);
* ``hysteretic_loss.py`` — the hysteretic double-DQN loss over traces, a TorchRL ``LossModule``;
* ``cert.py`` — concurrent experience replay trajectories;
* ``stacked_q.py`` — the networks of K seed-batched runs as one (acting, row packing); ``per_run.py`` — their
  per-run Adam, gradient clipping, target updates and update credit;
* ``dec_hdrqn.py`` — ``algo=dec_hdrqn`` / ``algo=dec_drqn``, which put them together (and ``CertTraining``, their
  learning);
* ``task_learners.py`` — a team of recurrent task-level learners for the teaching algorithms;
* ``teacher_store.py`` — a trained learner's experience recorded for distillation.
"""
