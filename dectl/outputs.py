"""The files of a run directory (docs/ARCHITECTURE.md "One run's outputs"), written so that a crash loses nothing.

* :class:`Table`: a CSV of one row per event (``metrics.csv``, ``meta_train.csv``), flushed row by row and
  truncatable to the row count a checkpoint recorded, so a resumed run never duplicates a row;
* :func:`atomic_write` (and :func:`write_text`, :func:`write_json`): write a file under a temporary name, fsync it,
  rename it over the target — a kill leaves either the old or the new file, never half of one (checkpoints,
  ``summary.json``, ``report.md``, ``advisers.pt``, a table cut back on resume);
* :func:`read_metrics`, :func:`versions`, :func:`resident_mb`.

This module imports neither torch nor any algorithm: ``experiments/report.py`` reads runs through it.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import platform
from collections.abc import Callable
from importlib import metadata
from pathlib import Path
from typing import IO, Any


def atomic_write(path: Path, write: Callable[[IO[bytes]], Any]) -> None:
    """Call ``write(file)`` on a temporary file beside ``path``, fsync it and rename it over ``path``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f"{path.name}.tmp{os.getpid()}")
    try:
        with open(tmp, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def write_text(path: Path, text: str) -> None:
    atomic_write(path, lambda f: f.write(text.encode()))


def write_json(path: Path, obj: Any) -> None:
    write_text(path, json.dumps(obj, indent=2))


class Table:
    """A CSV file of rows with a fixed header (``columns``; None: the first row's keys).

    ``append`` writes and flushes one row; a missing column is written as ``nan``. ``truncate(rows)`` keeps the
    header and the first ``rows`` rows (a resumed run drops what was written after its checkpoint).
    """

    def __init__(self, path: Path, columns: list[str] | None = None):
        self.path, self.columns = Path(path), list(columns) if columns is not None else None
        self.rows = 0

    def create(self) -> None:
        """Start the file anew (a header only, once the columns are known)."""
        self.path.parent.mkdir(parents=True, exist_ok=True)
        with open(self.path, "w", newline="") as f:
            if self.columns is not None:
                csv.writer(f).writerow(self.columns)
        self.rows = 0

    def truncate(self, rows: int) -> None:
        lines = []
        if self.path.is_file():
            with open(self.path, newline="") as f:
                lines = list(csv.reader(f))
        if self.columns is None and lines:
            self.columns = lines[0]
        kept = lines[1 : rows + 1]
        out = io.StringIO(newline="")
        if self.columns is not None:
            csv.writer(out).writerows([self.columns, *kept])
        write_text(self.path, out.getvalue())  # a kill mid-way keeps the old file, never half of it
        self.rows = len(kept)

    def append(self, row: dict[str, Any]) -> None:
        if self.columns is None:
            self.columns = list(row)
            self.create()
        with open(self.path, "a", newline="") as f:
            csv.writer(f).writerow([_fmt(row.get(c, math.nan)) for c in self.columns])
            f.flush()
        self.rows += 1

    def read(self) -> list[dict[str, float]]:
        return read_metrics(self.path)


def _fmt(value) -> str:
    if isinstance(value, float):
        return repr(round(value, 8)) if math.isfinite(value) else "nan"
    return str(value)


def read_metrics(path: Path) -> list[dict[str, float]]:
    """The rows of a run's CSV as floats (an empty cell is NaN)."""
    with open(path, newline="") as f:
        return [{k: float(v) if v not in ("", None) else math.nan for k, v in row.items()} for row in csv.DictReader(f)]


def versions() -> dict[str, str]:
    """Python's and the main packages' versions, for ``summary.json``."""
    out = {"python": platform.python_version()}
    for pkg in ("dectl", "torch", "torchrl", "tensordict", "hydra-core", "pettingzoo"):
        try:
            out[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            out[pkg] = "not installed"
    return out


def resident_mb() -> float:
    """Resident memory of this process in MiB (NaN where /proc is absent)."""
    try:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20
    except (OSError, ValueError):
        return math.nan
