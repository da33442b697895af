"""Atomic, self-describing checkpoints (docs/ARCHITECTURE.md "One run's outputs"; nothing lost on a crash).

A checkpoint is a plain nested dict of tensors and Python scalars saved with ``torch.save`` through
:func:`dectl.outputs.atomic_write` (temporary file, fsync, rename over ``checkpoints/last.pt``), so a kill at any
moment leaves either the previous or the new checkpoint. It
loads with ``torch.load(weights_only=True)``; anything else (a truncated file, another program's pickle, a checkpoint
of a different format) is refused with a :class:`CheckpointError`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import torch

from dectl.outputs import atomic_write

FORMAT = "dectl-checkpoint-v2"


class CheckpointError(RuntimeError):
    """A checkpoint that cannot be resumed from; the message says why."""


def save(path: Path, state: dict[str, Any]) -> None:
    atomic_write(path, lambda f: torch.save({"format": FORMAT, **state}, f))


def load(path: Path) -> dict[str, Any]:
    if not path.is_file():
        raise CheckpointError(f"no checkpoint at {path}: the run has not written one yet, nothing to resume.")
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as err:  # noqa: BLE001 - any unpickling failure means the same thing to the user
        first = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        raise CheckpointError(f"{path} is not a readable DecTL checkpoint (corrupt or foreign file: {first}).") from None
    if not isinstance(state, dict) or state.get("format") != FORMAT:
        raise CheckpointError(f"{path} is not a DecTL checkpoint of format {FORMAT}.")
    return state
