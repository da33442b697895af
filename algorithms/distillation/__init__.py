"""Multitask learning by policy distillation (docs/SPEC.md §3.3): teacher stores, losses and ``algo=distill``."""

from algorithms.distillation.distill import Distill, DistillConfig
from algorithms.distillation.loss import LOSSES, distillation_loss

__all__ = ["Distill", "DistillConfig", "LOSSES", "distillation_loss"]
