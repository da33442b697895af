"""Uniform grids over a bounded continuous observation space (``env.discretize`` of ``env=nuclear``).

A discrete-observation method (a tabular learner, a finite-state controller indexed by observation) runs on a
continuous domain through the index of the grid cell its observation falls in.
"""

from __future__ import annotations

import torch


def grid_index(obs: torch.Tensor, low: torch.Tensor, high: torch.Tensor, d: int) -> torch.Tensor:
    """The cell of a uniform d × … × d grid over the box [low, high] that each observation [..., k] falls in, as an
    int64 index [...] in [0, dᵏ), row-major (the first coordinate the most significant). A coordinate on a cell
    boundary belongs to the upper cell; values at ``high`` (or beyond the box) to the outermost cell."""
    if d < 1:
        raise ValueError(f"a grid needs d ≥ 1 cells per coordinate (got {d})")
    low, high = low.to(obs), high.to(obs)
    cell = torch.floor((obs - low) * d / (high - low)).clamp_(0, d - 1).long()
    weights = d ** torch.arange(obs.shape[-1] - 1, -1, -1, device=obs.device)
    return (cell * weights).sum(-1)
