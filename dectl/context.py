"""The runtime's services to a run's procedure — the one output layer (docs/ARCHITECTURE.md "One runtime").

Every run executes one *procedure*: the standard training loop (``runtime/training.py``) or an algorithm's own outer
loop (``Algorithm.procedure``, e.g. LeCTR's meta-training then meta-testing). A procedure writes its outputs only
through the :class:`RunContext` it is given, so run directories, resume and loggers work the same for all:

* ``table(name, columns)`` — a CSV in the run directory (``metrics.csv``, ``meta_train.csv``, …);
  ``write(table, row, step)`` appends a row and sends it to the experiment logger (``logger=``);
* ``progress(total, desc)`` — the progress bar (``budget.progress``);
* ``wall()`` — seconds this run has run, the time before a resume included;
* ``save_checkpoint(state)`` — an atomic ``checkpoints/last.pt`` holding the procedure's state, every table's row
  count and the wall-clock; on resume the context loads it at start (a missing, corrupt or foreign file is refused
  with a :class:`~dectl.checkpoint.CheckpointError`), cuts every table back to its checkpointed rows, and
  ``restore(load)`` hands the state to the procedure;
* ``save(name, obj)`` — an artifact beside the outputs (``advisers.pt``), written atomically;
* ``finish(summary, report, panels)`` — ``summary.json`` (with the fields every run has: status, algorithm,
  environment, seed, device, wall-clock, package versions), ``report.md`` and ``curve.png``;
* ``child_run(label, config, overrides)`` — the directory ``<run>/<label>/`` of a run that this run trains or
  stands for (a seed-batched job's runs, distillation's specialists): its ``.hydra/config.yaml`` and
  ``overrides.yaml`` (those of the single run it equals), and through the :class:`ChildRun` its tables (cut back
  on resume like this run's own, and checkpointed with them) and its ``summary.json``;
* ``train(exp)`` and ``run_child(exp, directory, name, resume)`` — the standard training loop on this directory, and
  an inner run in a directory of its own (a procedure of several phases: distillation's specialists, then its
  students); ``saved_state`` / ``discard_checkpoint()`` let such a procedure resume in the right phase.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
import yaml
from tqdm.auto import tqdm

from dectl import checkpoint
from dectl.outputs import Table, atomic_write, versions, write_json, write_text
from dectl.plots import Panel, plot_curves


@dataclass
class Outcome:
    """What a finished run hands back: its summary (as written), a report to print and a one-line headline."""

    summary: dict[str, Any]
    report: str = ""
    headline: str = ""


class Logger:
    """The experiment logger's interface, and the logger that adds no sink (``logger=csv``: the tables only)."""

    def log(self, row: dict[str, float], step: int) -> None:
        pass

    def begin_eval(self, step: int) -> None:
        """An evaluation at ``step`` begins (replaying loggers start a new recording)."""

    def eval_step(self, env, t: int, running=None) -> None:
        """The evaluation environment before its step ``t`` (and once after the last); ``running`` [M] bool marks
        the slots whose first episode is still going (a finished slot has auto-reset into a new episode)."""

    def close(self) -> None:
        pass


class ChildRun:
    """The directory of a run inside a run's (``RunContext.child_run``); its files are written through the parent's
    context, whose checkpoint holds its tables' rows."""

    def __init__(self, parent: RunContext, label: str):
        self.parent, self.label = parent, label
        self.path = parent.run_dir / label

    def table(self, name: str, columns: list[str] | None = None) -> Table:
        """The child's CSV ``name`` (created anew, or on resume cut back to the parent's checkpointed rows)."""
        return self.parent.table(f"{self.label}/{name}", columns)

    def finish(self, summary: dict[str, Any]) -> dict[str, Any]:
        """The child's ``summary.json``: ``summary`` with the fields every run has (the parent's, ``summary``
        overriding them: e.g. the child's own seed) and the package versions; returns what was written."""
        full = {"status": "completed", **self.parent.fields, **summary, "versions": versions()}
        write_json(self.path / "summary.json", full)
        return full


class RunContext:
    """Services of one run directory; see the module docstring. ``fields`` go into every summary (algo, env,
    seed, device); ``logger`` is the second sink (a :class:`Logger`)."""

    CHECKPOINT = Path("checkpoints") / "last.pt"

    def __init__(self, run_dir: Path, name: str = "run", *, fields: dict[str, Any] | None = None,
                 progress: bool = True, logger=None, resume: bool = False):
        self.run_dir, self.name = Path(run_dir), name
        self.fields, self.show_progress = dict(fields or {}), progress
        self.logger = logger or Logger()
        self.resuming = resume
        self.run_dir.mkdir(parents=True, exist_ok=True)
        self._tables: dict[str, Table] = {}
        self._saved = checkpoint.load(self.checkpoint_path) if resume else None
        self._offset = float(self._saved["wall_time_s"]) if self._saved else 0.0
        self._start = time.perf_counter()
        self.train: Callable[[Any], Outcome] | None = None
        """``train(exp)``: the standard training loop of ``exp`` on this run directory (set by the runtime)."""
        self.run_child: Callable[[Any, Path, str, bool], Outcome] | None = None
        """``run_child(exp, directory, name, resume)``: ``exp`` as a run of its own in ``directory`` (set by the
        runtime): the inner phases of a procedure, e.g. distillation's specialists."""

    @property
    def checkpoint_path(self) -> Path:
        return self.run_dir / self.CHECKPOINT

    # ------------------------------------------------------------------ time and progress
    def begin(self) -> None:
        """Start the run's clock (the runtime calls it when the procedure starts running: setup is not timed)."""
        self._start = time.perf_counter()

    def wall(self) -> float:
        return self._offset + time.perf_counter() - self._start

    def progress(self, total: int, desc: str, initial: int = 0, unit: str = "frame") -> tqdm:
        return tqdm(total=total, initial=min(initial, total), unit=unit, disable=not self.show_progress, desc=desc,
                    dynamic_ncols=True, mininterval=0.5)

    # ------------------------------------------------------------------ tables and the logger
    def table(self, name: str, columns: list[str] | None = None) -> Table:
        """The run's CSV ``name`` (created anew, or on resume cut back to its checkpointed rows)."""
        table = Table(self.run_dir / name, columns)
        if self._saved is not None:
            table.truncate(int(self._saved["tables"].get(name, 0)))
        else:
            table.create()
        self._tables[name] = table
        return table

    def child_run(self, label: str, config: dict[str, Any], overrides: list[str]) -> ChildRun:
        """The run directory ``<run>/<label>/`` with the composed ``config`` and command-line ``overrides`` of the
        run it equals (``.hydra/config.yaml``, ``.hydra/overrides.yaml``, as Hydra writes them for a run it
        launches)."""
        child = ChildRun(self, label)
        hydra = child.path / ".hydra"
        write_text(hydra / "config.yaml", yaml.safe_dump(config, sort_keys=False))
        write_text(hydra / "overrides.yaml", yaml.safe_dump(overrides))
        return child

    def write(self, table: Table, row: dict[str, Any], step: int, prefix: str = "") -> None:
        table.append(row)
        self.logger.log({f"{prefix}{k}": v for k, v in row.items()} if prefix else row, step)

    # ------------------------------------------------------------------ checkpoints and artifacts
    def save_checkpoint(self, state: dict[str, Any]) -> None:
        checkpoint.save(self.checkpoint_path, {
            "procedure": state, "tables": {name: t.rows for name, t in self._tables.items()},
            "wall_time_s": self.wall()})

    @property
    def saved_state(self) -> dict[str, Any] | None:
        """The checkpointed procedure state a resume starts from (None: a fresh run)."""
        return None if self._saved is None else self._saved["procedure"]

    def discard_checkpoint(self) -> None:
        """Start afresh although resuming (a procedure whose checkpoint marks a phase with nothing to restore)."""
        self._saved, self.resuming = None, False

    def restore(self, load: Callable[[dict[str, Any]], None]) -> bool:
        """On resume, ``load(state)`` with the checkpointed procedure state (True); else nothing (False). A state
        that does not fit (``load`` raises KeyError, RuntimeError, TypeError or ValueError) is a CheckpointError."""
        if self._saved is None:
            return False
        try:
            load(self._saved["procedure"])
        except (KeyError, RuntimeError, TypeError, ValueError) as err:
            raise checkpoint.CheckpointError(
                f"{self.checkpoint_path} does not match this run's algorithm and environment "
                f"({type(err).__name__}: {err})."
            ) from None
        return True

    def save(self, name: str, obj: Any) -> Path:
        path = self.run_dir / name
        atomic_write(path, lambda f: torch.save(obj, f))
        return path

    # ------------------------------------------------------------------ the end
    def finish(self, summary: dict[str, Any], *, report: str = "", panels: Sequence[Panel] = (), title: str = "",
               xlabel: str = "frames", headline: str = "") -> Outcome:
        full = {"status": "completed", **self.fields, **summary}
        full.setdefault("wall_time_s", self.wall())
        full["versions"] = versions()
        write_json(self.run_dir / "summary.json", full)
        if report:
            write_text(self.run_dir / "report.md", report)
        if panels:
            plot_curves(self.run_dir / "curve.png", panels, title, xlabel)
        return Outcome(full, report, headline)

    def close(self) -> None:
        self.logger.close()

    def __enter__(self) -> RunContext:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
