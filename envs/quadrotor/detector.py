"""Macro-observations of the ground target: which lattice cell a vehicle's detector reports.

A detector maps the true target cell seen by each vehicle to a reported cell or "missed" (the value ``cells``). The
environment only calls :meth:`Detector.observe`, so a learned observation model can replace :class:`NoisyDetector`
by implementing the same method.
"""

from __future__ import annotations

from typing import Protocol

import torch


class Detector(Protocol):
    def observe(self, true_cells: torch.Tensor, rand) -> torch.Tensor:
        """Reported cells [k, n] (int64; ``cells`` = missed) for the true target cells [k, n]; ``rand(*shape)``
        draws uniforms from the environment's generator."""


class NoisyDetector:
    """Misses the target with probability ``flicker``; otherwise reports a uniformly drawn wrong cell with
    probability ``confusion`` and the true cell else."""

    def __init__(self, cells: int, flicker: float, confusion: float):
        self.cells, self.flicker, self.confusion = cells, flicker, confusion

    def observe(self, true_cells: torch.Tensor, rand) -> torch.Tensor:
        u = rand(3, *true_cells.shape)
        wrong = (true_cells + 1 + (u[2] * (self.cells - 1)).long().clamp(max=self.cells - 2)) % self.cells
        reported = torch.where(u[1] < self.confusion, wrong, true_cells)
        return reported.masked_fill(u[0] < self.flicker, self.cells)
