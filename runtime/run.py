"""One run of an experiment through the one runtime: the run directory's services, then its procedure.

``run_experiment(exp, run_dir)`` opens a :class:`~dectl.context.RunContext` on ``run_dir`` (with the experiment
logger and, when resuming, the last checkpoint), builds the experiment's procedure — the algorithm's own outer loop
or the standard training loop — and returns the :class:`~dectl.context.Outcome` it finishes with. The context also
carries the runtime's two services to a procedure of several phases: ``ctx.train(exp)`` runs the standard training
loop on this run directory, ``ctx.run_child(exp, directory, name, resume)`` an inner run in a directory of its own.
"""

from __future__ import annotations

from pathlib import Path

from dectl.context import Outcome, RunContext
from runtime.config import Experiment
from runtime.loggers import make_logger
from runtime.training import TrainingLoop


def run_experiment(exp: Experiment, run_dir: Path | str, name: str = "run", resume: bool = False) -> Outcome:
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    fields = {"algo": exp.algo.name, "env": exp.info.name, "seed": exp.top.seed, "device": str(exp.device())}
    ctx = RunContext(run_dir, name, fields=fields, progress=exp.budget.progress, resume=resume)
    ctx.logger = make_logger(exp.logger, run_dir, name)
    ctx.train = lambda inner: TrainingLoop(inner, ctx).run()
    ctx.run_child = lambda inner, directory, label, again: run_experiment(inner, directory, label, resume=again)
    with ctx:
        procedure = exp.procedure(exp, ctx)
        ctx.begin()
        return procedure.run()
