"""Policy search over finite-state controllers (docs/SPEC.md §3.7-3.8): controller batches and their sampling
distributions, exact and Monte Carlo evaluation, G-DICE and Monte Carlo search."""

from algorithms.fsc.gdice import GDice, MCSearch

__all__ = ["GDice", "MCSearch"]
