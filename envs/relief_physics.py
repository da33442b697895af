"""The relief mission's physical layer (``env.physics=quadrotor``, docs/SPEC.md §2.11): its go-to macro-actions
flown on the MuJoCo quadrotor of ``envs/quadrotor``.

The base and the m sites are cells of a row of ``physics_spacing`` metres apart (base at column 0, site j at column
j + 1). Once per process and config, ``physics_flights`` flights of one vehicle between each ordered pair of those
cells are flown in one MuJoCo scene (one world per flight; the cascaded controller at the physics rate; a constant
horizontal wind per flight, |N(0, wind²)| N in a uniform direction; a flight ends at its waypoint within the
tolerance, at a crash — tilt or contact — or at the timeout). The domain then draws each flight's duration
(⌈seconds / ``physics_seconds_per_step``⌉ steps; ``go_base`` adds the recharge) and whether it crashed (a timeout
counts as a crash: the vehicle is lost) from the recorded flights of its pair, one uniform per flight. The flights
are recorded, not flown in the loop: a macro-action costs a table lookup, so policies are evaluated and searched at
the table domain's speed (the in-loop cost is measured in docs/benchmarks.md).
"""

from __future__ import annotations

import functools
import math
import time

import numpy as np
import torch

from envs.quadrotor.env import QuadrotorConfig


@functools.lru_cache(maxsize=8)
def flight_library(locations: int, spacing: float, wind: float, flights: int, seconds_per_step: float,
                   timeout: float, seed: int) -> tuple[torch.Tensor, torch.Tensor, float]:
    """(steps [L, L, F] int64, crashed [L, L, F] bool, wall-clock seconds) of F recorded flights between each ordered
    pair of the L locations (the diagonal: one step, no crash)."""
    config = QuadrotorConfig(n_agents=1, rows=1, cols=locations, spacing=spacing, ma_timeout=timeout)
    pairs = [(a, b) for a in range(locations) for b in range(locations) if a != b]
    W = len(pairs) * flights
    worlds = config.worlds(W)
    start = np.repeat([a for a, _ in pairs], flights)
    goal = np.repeat([b for _, b in pairs], flights)
    rng = np.random.default_rng(seed)
    strength, angle = wind * np.abs(rng.standard_normal(W)), rng.uniform(0, 2 * math.pi, W)
    worlds.wind[:, 0], worlds.wind[:, 1] = strength * np.cos(angle), strength * np.sin(angle)
    worlds.place(np.arange(W), start[:, None])
    began = time.perf_counter()
    with np.errstate(all="ignore"):
        epoch = worlds.fly(worlds.waypoints(np.arange(W), goal[:, None]), np.zeros((W, 1), bool), timeout)
    wall = time.perf_counter() - began
    steps = torch.ones(locations, locations, flights, dtype=torch.long)
    crashed = torch.zeros(locations, locations, flights, dtype=torch.bool)
    seconds = torch.from_numpy(np.ceil(epoch.duration / seconds_per_step - 1e-9)).long().clamp(min=1)
    lost = torch.from_numpy(epoch.crashed[:, 0] | ~epoch.reached[:, 0])
    for k, (a, b) in enumerate(pairs):
        steps[a, b] = seconds[k * flights:(k + 1) * flights]
        crashed[a, b] = lost[k * flights:(k + 1) * flights]
    return steps, crashed, wall
