"""Recurrent value learners (docs/SPEC.md §3.1–3.2): Dec-DRQN and Dec-HDRQN.

* ``network.py`` — per-agent recurrent Q-networks stacked along the agent dimension (written-out backward pass, and
  a plain-autograd twin);
* ``hysteretic_loss.py`` — the hysteretic double-DQN loss over traces, a TorchRL ``LossModule``;
* ``cert.py`` — concurrent experience replay trajectories;
* ``dec_hdrqn.py`` — ``algo=dec_hdrqn`` / ``algo=dec_drqn``, which put the three together.
"""
