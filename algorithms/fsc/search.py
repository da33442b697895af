"""What G-DICE and EPSCKO share as procedures (docs/SPEC.md §3.8, §3.10): the seed-batched runs and their
``metrics.csv`` tables, the iteration loop with its rows, progress bar and checkpoints, and the summary of the
returned controllers. A search implements ``step()`` (one iteration: stats [S] per column), ``state``/``load``,
``close()`` and ``finish()``, which hands :meth:`SearchProcedure.conclude` its re-evaluated values."""

from __future__ import annotations

import math
from collections.abc import Callable

import torch

from algorithms.base import Procedure
from dectl.context import Outcome
from dectl.plots import Panel


class SearchProcedure(Procedure):
    """A seed-batched policy search (module docstring)."""

    def __init__(self, exp, ctx, columns: tuple[str, ...]):
        super().__init__(exp, ctx)
        self.cfg, self.info, self.device = exp.algo, exp.info, exp.device()
        self.runs = exp.algorithm.runs_of(self.cfg, exp.top.seed, exp.top.seeds)
        self.seeds = [run.seed for run in self.runs]
        S = len(self.seeds)
        self.generators = [torch.Generator(device=self.device).manual_seed(s) for s in self.seeds]
        self.worst = torch.full((S,), -math.inf, dtype=torch.float64, device=self.device)
        self.best = torch.full((S,), -math.inf, dtype=torch.float64, device=self.device)
        self.history = torch.empty(S, 0, dtype=torch.float64, device=self.device)
        self.iteration = self.evaluations = 0
        if len(self.runs) > 1:  # a seed-batched job: one run directory per seed
            self.children = [self.child(run) for run in self.runs]
            self.tables = [child.table("metrics.csv", list(columns)) for child in self.children]
        else:
            self.children, self.tables = [], [ctx.table("metrics.csv", list(columns))]

    def step(self) -> dict[str, torch.Tensor]:
        raise NotImplementedError

    def state(self) -> dict:
        raise NotImplementedError

    def load(self, state: dict) -> None:
        raise NotImplementedError

    def close(self) -> None:
        """Release the evaluation environments."""

    def postfix(self, stats: dict[str, torch.Tensor]) -> dict[str, str]:
        """The progress bar's figures after an iteration."""
        return {"best": f"{float(self.best.mean()):.3f}"}

    def finish(self) -> Outcome:
        raise NotImplementedError

    def run(self) -> Outcome:
        ctx, cfg = self.ctx, self.cfg
        ctx.restore(self.load)
        bar = ctx.progress(cfg.iterations, f"{cfg.name} on {self.info.name}", self.iteration, unit="iteration")
        try:
            while self.iteration < cfg.iterations:
                stats = self.step()
                for s, (run, table) in enumerate(zip(self.runs, self.tables, strict=True)):
                    row = {"iteration": self.iteration, "evaluations": self.evaluations, "wall_time_s": ctx.wall(),
                           "best": float(self.best[s]), **{key: float(v[s]) for key, v in stats.items()}}
                    ctx.write(table, row, self.iteration, prefix=f"{run.label}/" if run.label else "")
                bar.update(1)
                bar.set_postfix(**self.postfix(stats))
                if self.iteration % cfg.checkpoint_every == 0 or self.iteration == cfg.iterations:
                    ctx.save_checkpoint(self.state())
        finally:
            bar.close()
            self.close()
        return self.finish()

    def conclude(self, value: torch.Tensor, se: torch.Tensor, how: str,
                 per_run: Callable[[int, list[dict]], tuple[dict, dict]], panels: dict[str, str],
                 counted: str) -> Outcome:
        """Each run's ``policy.pt`` and summary — its re-evaluated ``value`` [S] ± ``se`` (by ``how``), with what
        ``per_run(s, rows)`` adds (summary entries, the ``policy.pt`` payload) — the panels (column → title) and
        the headline (``counted``: what ``evaluations`` counts)."""
        ctx, cfg = self.ctx, self.cfg
        summaries, curves = [], {}
        for s, (run, table) in enumerate(zip(self.runs, self.tables, strict=True)):
            rows = table.read()
            extra, policy = per_run(s, rows)
            ctx.save(f"{run.label}/policy.pt" if run.label else "policy.pt", policy)
            summary = {"seed": run.seed, "value": float(value[s]), "value_se": float(se[s]), "value_by": how,
                       **extra, "best_estimate": float(self.best[s]), "iterations": self.iteration,
                       "evaluations": self.evaluations, "wall_time_s": ctx.wall()}
            summaries.append(self.children[s].finish(summary) if self.children else summary)
            x = [r["iteration"] for r in rows]
            for key in panels:
                curves.setdefault(key, (x, []))[1].append([r[key] for r in rows])
        shown = [Panel(title, {key: curves[key]}) for key, title in panels.items()]
        mean = sum(x["value"] for x in summaries) / len(summaries)
        headline = (f"returned controller{'s' if len(summaries) > 1 else ''}: value {mean:.4f} ({how}"
                    + (f"; mean of {len(summaries)} runs" if len(summaries) > 1 else "")
                    + f") | {self.iteration} iterations, {self.evaluations} {counted} per run in {ctx.wall():.1f} s")
        summary = summaries[0] if not self.children else {
            "runs": [run.label for run in self.runs], "value": mean, "values": [x["value"] for x in summaries],
            "value_by": how, "iterations": self.iteration, "wall_time_s": ctx.wall()}
        return ctx.finish(summary, panels=shown, title=f"{cfg.name} on {self.info.name}", xlabel="iteration",
                          headline=headline)
