"""Policy search over finite-state controllers (docs/SPEC.md §3.7-3.10): controller batches and their sampling
distributions, exact and Monte Carlo evaluation, G-DICE and Monte Carlo search, and SK-FSA controllers over
continuous observations learned by EPSCKO."""

from algorithms.fsc.epscko import Epscko
from algorithms.fsc.gdice import GDice, MCSearch

__all__ = ["Epscko", "GDice", "MCSearch"]
