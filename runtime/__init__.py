"""The top layer (docs/ARCHITECTURE.md "Layers"): composing and validating an experiment (``config.py``), the standard
training loop (``training.py``), running an experiment's procedure on a run directory (``run.py``) and the experiment
loggers (``loggers.py``)."""
