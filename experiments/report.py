"""Report a sweep: learning curves with 95% bootstrap CIs, AUC/final tables and pairwise Welch tests (docs/SPEC.md §3.6).

    python experiments/report.py outputs/multirun/2026-12-12/10-00-00 [--metric eval_return] [--also COLUMN ...]
                                                                      [--out DIR]
    python experiments/report.py outputs/multirun/<date>/<time> --tasks   # task families (env=multitask, C5)
    python experiments/report.py outputs/multirun/<date>/<time> --metric iteration_best --reach 0.95  # a search

Runs are grouped by their Hydra overrides without ``seed``. A run of several independent sessions (``algo.sessions``
> 1, e.g. a teaching baseline; or a LeCTR run, which meta-tests sessions on held-out seeds) lists them in its
``summary.json``, and the table's statistics then count every session as a sample (seeds × sessions), with the
advice each exchanged as an extra column. A seed-batched job (``seeds`` > 1 or ``algo.vary``) contributes the run
directories of its sessions, each with the overrides of the single run it equals. Only the run directories' own files are read
(``.hydra/overrides.yaml``, ``metrics.csv``, ``summary.json``), so partial sweeps work: a job that is missing or did
not finish is counted under ``incomplete`` and left out of the statistics. Writes ``report.md``, ``report.csv``,
``tests.csv`` and ``curves.png`` into the sweep directory (or ``--out``) and prints the Markdown table.

``--value KEY`` reports instead each run's returned policy's value — its ``summary.json`` entry KEY (a policy
search's re-evaluated ``value``), or, for a run without one (a learner), the final value of the ``--metric`` column —
per group with 95% bootstrap CIs and Welch tests against the best group (``--versus LABEL``: the group whose label
contains LABEL) (``values.md``, ``values.csv``); several keys give a column each, ``--file NAME`` reads them from
each run's JSON file NAME instead (C13's ``deployed.json``); ``--x
CONFIG_KEY`` also plots it against a numeric config entry read off each run's ``.hydra/config.yaml`` (e.g.
``env.discretize``: one line per algorithm, runs without the entry as horizontal bands; ``values.png``)::

    python experiments/report.py outputs/multirun/<date>/<time> --value value --metric eval_discounted_return --x env.discretize

``--methods [STAT]`` reports LeCTR runs against every method meta-tested beside them (their ``per_session`` lists):
per meta-training seed and pooled over seeds, mean [95% bootstrap CI] over held-out sessions, Welch tests of LeCTR
against each method, and in how many seeds LeCTR is higher with p < 0.05 (``methods.md``, ``methods.csv``,
``methods.png``)::

    python experiments/report.py outputs/multirun/<date>/<time> --methods

``--tasks`` reports runs on a task family (``env=multitask``) per task instead: every group's final greedy return and
success on each task (its ``eval_return[<task>]`` columns) beside the specialists a distill job trained for that task
(``<job>/specialists/<task>/``, evaluated on their own task), with Welch tests between them (``tasks.md``,
``tasks.csv``, ``tasks.png``).
"""

from __future__ import annotations

import argparse
import csv
import itertools
import json
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402
import yaml  # noqa: E402

from dectl.outputs import Table, read_metrics, write_text  # noqa: E402
from dectl.plots import Panel, plot_curves  # noqa: E402
from dectl.stats import bootstrap_ci, curve_auc, curve_final, welch_test  # noqa: E402


@dataclass
class Group:
    label: str
    frames: list[np.ndarray] = field(default_factory=list)
    """Each run's x values: its metrics.csv's first column (``frames`` of a training run, ``iteration`` of a policy
    search)."""
    x_name: str = "frames"
    curves: list[np.ndarray] = field(default_factory=list)
    seeds: list[int] = field(default_factory=list)
    success: list[float] = field(default_factory=list)
    also: dict[str, list[float]] = field(default_factory=dict)
    """Final value (mean of the last 10% of evaluations) of each ``--also`` column, per seed."""
    sessions: dict[str, list[float]] = field(default_factory=dict)
    """Runs of independent sessions: per session AUC, final return and advice exchanged (``per_session``)."""
    incomplete: int = 0

    @property
    def auc(self) -> list[float]:
        return self.sessions.get("auc_return") or [curve_auc(c) for c in self.curves]

    @property
    def final(self) -> list[float]:
        return self.sessions.get("final_return") or [curve_final(c) for c in self.curves]


def without_seed(overrides: list[str]) -> list[str]:
    return sorted(o for o in overrides if o.split("=", 1)[0].lstrip("+~") != "seed")


def is_run(path: Path) -> bool:
    return (path / ".hydra" / "overrides.yaml").is_file()


def run_dirs(sweep: Path) -> list[Path]:
    """The runs of a sweep directory (or of one seed-batched job): its job directories, with a seed-batched job
    standing for its sessions' directories."""
    out = []
    for job in sorted(p for p in sweep.iterdir() if p.is_dir()):
        sessions = [p for p in sorted(job.iterdir()) if p.is_dir() and is_run(p)]
        out += sessions or ([job] if is_run(job) else [])
    return out


def labelled_runs(sweep: Path) -> tuple[list[tuple[Path, str]], list[str]]:
    """Each run with its group's label (the overrides, without ``seed``, that vary across the sweep), and the
    overrides common to all runs."""
    runs = {run: without_seed(yaml.safe_load((run / ".hydra" / "overrides.yaml").read_text()) or [])
            for run in run_dirs(sweep)}
    common = sorted(set.intersection(*(set(o) for o in runs.values()))) if runs else []
    return [(run, " ".join(o for o in overrides if o not in common) or "(all runs)")
            for run, overrides in runs.items()], common


def collect(sweep: Path, metric: str, also: tuple[str, ...] = ()) -> tuple[dict[str, Group], list[str]]:
    """Groups keyed by the overrides that vary across the sweep, and the overrides common to all runs."""
    runs, common = labelled_runs(sweep)
    groups: dict[str, Group] = {}
    for run, label in runs:
        group = groups.setdefault(label, Group(label))
        summary_file, metrics_file = run / "summary.json", run / "metrics.csv"
        try:
            summary = json.loads(summary_file.read_text())
            rows = read_metrics(metrics_file)
        except (OSError, ValueError):
            group.incomplete += 1
            continue
        if summary.get("status") != "completed" or not rows or metric not in rows[0]:
            group.incomplete += 1
            continue
        group.x_name = next(iter(rows[0]))
        group.frames.append(np.array([r[group.x_name] for r in rows]))
        group.curves.append(np.array([r[metric] for r in rows]))
        group.seeds.append(int(summary.get("seed", -1)))
        group.success.append(float(summary.get("final_success", math.nan)))
        per_session = summary.get("per_session", {})
        own = per_session.get("lectr") or per_session.get("sessions")
        if own and metric == "eval_return":  # the per-session lists are of the (undiscounted) return
            for key in ("auc_return", "final_return", "advice_given"):
                if key in own:
                    group.sessions.setdefault(key, []).extend(own[key])
        for column in also:
            values = [r.get(column, math.nan) for r in rows]
            group.also.setdefault(column, []).append(curve_final(values))
    return groups, common


def fmt_ci(values: list[float]) -> str:
    mean, lo, hi = bootstrap_ci(values)
    return "—" if math.isnan(mean) else f"{mean:.3f} [{lo:.3f}, {hi:.3f}]"


def table_rows(groups: dict[str, Group]) -> list[dict[str, str]]:
    rows = []
    for g in groups.values():
        rows.append({
            "group": g.label, "seeds": str(len(g.curves)), "incomplete": str(g.incomplete),
            "auc": fmt_ci(g.auc), "final": fmt_ci(g.final), "final_success": fmt_ci(g.success),
            **{f"final {column}": fmt_ci(values) for column, values in g.also.items()},
            **({"sessions": str(len(g.sessions["auc_return"]))} if g.sessions else {}),
            **({"advice exchanged": fmt_ci(g.sessions["advice_given"])} if "advice_given" in g.sessions else {}),
        })
    return rows


def test_rows(groups: dict[str, Group]) -> list[dict[str, str]]:
    rows = []
    for a, b in itertools.combinations([g for g in groups.values() if g.curves], 2):
        for stat in ("auc", "final"):
            t, p = welch_test(getattr(a, stat), getattr(b, stat))
            diff = float(np.mean(getattr(a, stat)) - np.mean(getattr(b, stat)))
            verdict = "" if math.isnan(p) else ("A > B" if diff > 0 else "A < B") if p < 0.05 else "n.s."
            rows.append({"A": a.label, "B": b.label, "stat": stat, "diff": f"{diff:+.3f}",
                         "t": f"{t:.2f}", "p": f"{p:.3g}", "verdict": verdict})
    return rows


def reach_rows(groups: dict[str, Group], fraction: float) -> tuple[list[dict[str, str]], str]:
    """How soon each run gets ``fraction`` of the way from where the runs start (their mean first value) to the best
    group's mean final value: the first x (its metrics.csv's first column) at which its curve is at or beyond that
    level, mean [95% CI] over the runs that get there (DecTL's definition); and a sentence saying the level."""
    ran = [g for g in groups.values() if g.curves]
    if not ran:
        return [], ""
    best = max(float(np.mean(g.final)) for g in ran)
    start = float(np.mean([c[0] for g in ran for c in g.curves]))
    level = start + fraction * (best - start)
    rows = []
    for g in ran:
        firsts = [float(x[np.argmax(c >= level)]) if (c >= level).any() else math.nan
                  for x, c in zip(g.frames, g.curves, strict=True)]
        reached = [v for v in firsts if not math.isnan(v)]
        rows.append({"group": g.label, f"{g.x_name} to reach": fmt_ci(reached) if reached else "—",
                     "reached": f"{len(reached)}/{len(firsts)}"})
    text = (f"Level: {fraction:.0%} of the way from the mean first value {start:.3f} to the best group's mean final "
            f"value {best:.3f}, i.e. {level:.3f}.")
    return rows, text


def markdown(rows: list[dict[str, str]]) -> str:
    if not rows:
        return "(nothing to report)\n"
    keys = list(dict.fromkeys(k for r in rows for k in r))
    lines = ["| " + " | ".join(keys) + " |", "|" + "---|" * len(keys)]
    lines += ["| " + " | ".join(r.get(k, "—") for k in keys) + " |" for r in rows]
    return "\n".join(lines) + "\n"


def write_csv(path: Path, rows: list[dict[str, str]]) -> None:
    table = Table(path, list(dict.fromkeys(k for r in rows for k in r)))
    table.create()
    for row in rows:
        table.append({k: row.get(k, "") for k in table.columns})


def plot(groups: dict[str, Group], metric: str, path: Path) -> None:
    """The groups' curves; a group evaluated over less than a quarter of the longest runs' frames (a fixed policy's
    short control run) is drawn as a dashed level at its mean final value instead."""
    curves, levels = {}, {}
    longest = max((float(g.frames[0][-1]) for g in groups.values() if g.curves and len(g.frames[0])), default=0.0)
    for g in groups.values():
        if g.curves:
            n = min(len(c) for c in g.curves)
            label = f"{g.label} (n={len(g.curves)})"
            if longest > 0 and float(g.frames[0][n - 1]) < 0.25 * longest:
                levels[f"{label}: final, evaluated to {int(g.frames[0][n - 1])} {g.x_name}"] = float(np.mean(g.final))
            else:
                curves[label] = (g.frames[0][:n], np.stack([c[:n] for c in g.curves]))
    x_name = next((g.x_name for g in groups.values() if g.curves), "frames")
    plot_curves(path, [Panel(metric.replace("_", " "), curves, levels)], legend=True, dpi=120, xlabel=x_name)


SPECIALIST = "specialist (own task)"


def task_labels_of(sweep: Path) -> list[str]:
    """The tasks of the sweep's task-family runs (their ``eval_return[<task>]`` columns), in column order."""
    labels = []
    for run in run_dirs(sweep):
        try:
            header = (run / "metrics.csv").read_text().splitlines()[0]
        except (OSError, IndexError):
            continue
        for column in next(csv.reader([header])):
            if column.startswith("eval_return[") and column[12:-1] not in labels:
                labels.append(column[12:-1])
    return labels


def specialist_key(run: Path) -> str:
    """What makes two specialist runs the same run: their task, learner (not the store it records), frames, seed."""
    cfg = yaml.safe_load((run / ".hydra" / "config.yaml").read_text()) or {}
    learner = {k: v for k, v in (cfg.get("algo") or {}).items() if k not in ("teacher_store_episodes", "store_epsilon")}
    return json.dumps([cfg.get("env"), learner, (cfg.get("budget") or {}).get("frames"), cfg.get("seed")],
                      sort_keys=True, default=str)


def specialist_runs(sweep: Path) -> dict[str, list[Path]]:
    """task -> the specialist runs (``<job>/specialists/<task>/``, or its sessions) of the sweep's distill jobs; a
    specialist that several jobs trained alike (the arms of a sweep over distillation options) counts once."""
    out: dict[str, list[Path]] = {}
    seen: set[str] = set()
    for job in sorted(p for p in sweep.iterdir() if p.is_dir()):
        root = job / "specialists"
        if root.is_dir():
            for task in sorted(p for p in root.iterdir() if p.is_dir()):
                sessions = [p for p in sorted(task.iterdir()) if p.is_dir() and is_run(p)]
                for run in sessions or [task]:
                    key = specialist_key(run) if (run / ".hydra" / "config.yaml").is_file() else str(run)
                    if key not in seen:
                        seen.add(key)
                        out.setdefault(task.name, []).append(run)
    return out


def completed_rows(run: Path) -> list[dict[str, float]] | None:
    """The metrics of a completed run; None when it is unfinished or unreadable."""
    try:
        summary = json.loads((run / "summary.json").read_text())
        rows = read_metrics(run / "metrics.csv")
    except (OSError, ValueError):
        return None
    return rows if summary.get("status") == "completed" and rows else None


def task_report(sweep: Path, out: Path) -> str:
    """Per task: the specialists (on their own task) and every task-family group (all tasks, task unseen), final
    greedy return, discounted return and success, mean [95% CI] over seeds, Welch tests of the discounted return
    between them; ``tasks.png`` of the discounted-return curves."""
    labels = task_labels_of(sweep)
    if not labels:
        raise SystemExit(f"error: {sweep} holds no task-family run (no eval_return[<task>] columns; env=multitask).")
    specialists = specialist_runs(sweep)
    rows, tests, panels = [], [], []
    for task in labels:
        methods: dict[str, dict[str, list]] = {}
        for column, key in ((f"eval_return[{task}]", "return"), (f"eval_discounted_return[{task}]", "discounted"),
                            (f"eval_success[{task}]", "success")):
            groups, _ = collect(sweep, column)
            for g in groups.values():
                if g.curves:
                    entry = methods.setdefault(g.label, {"return": [], "discounted": [], "success": [], "curves": []})
                    entry[key] = g.final
                    if key == "discounted":
                        entry["curves"] = list(zip(g.frames, g.curves, strict=True))
        for run in specialists.get(task, []):  # on their own task: the plain columns
            own = completed_rows(run)
            if own is not None:
                entry = methods.setdefault(SPECIALIST, {"return": [], "discounted": [], "success": [], "curves": []})
                for key, column in (("return", "eval_return"), ("discounted", "eval_discounted_return"),
                                    ("success", "eval_success")):
                    entry[key].append(curve_final([r[column] for r in own]))
                entry["curves"].append((np.array([r["frames"] for r in own]),
                                        np.array([r["eval_discounted_return"] for r in own])))
        rows += [{"task": task, "policy": label, "seeds": str(len(m["return"])), "final return": fmt_ci(m["return"]),
                  "final discounted return": fmt_ci(m["discounted"]), "final success": fmt_ci(m["success"])} for label, m in methods.items()]
        for a, b in itertools.combinations(methods, 2):
            t, p = welch_test(methods[a]["discounted"], methods[b]["discounted"])
            diff = float(np.mean(methods[a]["discounted"]) - np.mean(methods[b]["discounted"]))
            verdict = "" if math.isnan(p) else ("A > B" if diff > 0 else "A < B") if p < 0.05 else "n.s."
            tests.append({"task": task, "A": a, "B": b, "final discounted return diff": f"{diff:+.3f}", "t": f"{t:.2f}",
                          "p": f"{p:.3g}", "verdict": verdict})
        curves = {}
        for label, m in methods.items():
            if m["curves"]:
                n = min(len(c) for _, c in m["curves"])
                frames = m["curves"][0][0][:n]
                curves[label] = (frames / max(frames[-1], 1), np.stack([c[:n] for _, c in m["curves"]]))
        panels.append(Panel(f"greedy discounted return, {task}", curves))
    text = (f"# Per-task report: {sweep}\n\nEvery task-family run is evaluated on every task without being told "
            "which; a specialist only on its own. Final = mean of the last 10% of evaluations; mean [95% bootstrap "
            "CI] over seeds.\n\n" + markdown(rows) + "\n## Welch t-tests per task (final discounted return, two-sided)\n\n"
            + markdown(tests))
    write_text(out / "tasks.md", text)
    write_csv(out / "tasks.csv", rows)
    plot_curves(out / "tasks.png", panels, "per-task greedy discounted return", xlabel="fraction of each run's frames",
                legend=True, dpi=120)
    return text


@dataclass
class ValueGroup:
    label: str
    algo: str = ""
    x: float | None = None
    values: list[float] = field(default_factory=list)
    """The first key's value of each run (the plot's)."""
    incomplete: int = 0
    keyed: dict[str, list[float]] = field(default_factory=dict)
    """Every key's value of each run."""


def config_entry(run: Path, dotted: str):
    """A run's resolved config entry (``.hydra/config.yaml``), None where it has none."""
    node = yaml.safe_load((run / ".hydra" / "config.yaml").read_text()) if (run / ".hydra" / "config.yaml").is_file() \
        else None
    for part in dotted.split("."):
        if not isinstance(node, dict) or part not in node:
            return None
        node = node[part]
    return node


def collect_values(sweep: Path, keys: str | list[str], metric: str, x: str | None,
                   source: str = "summary.json") -> dict[str, ValueGroup]:
    """Groups (as :func:`collect`) of each run's returned policy's value (module docstring): ``keys`` of its
    summary.json, or of the JSON file ``source`` in its directory (e.g. ``deployed.json``)."""
    keys = [keys] if isinstance(keys, str) else list(keys)
    groups: dict[str, ValueGroup] = {}
    for run, label in labelled_runs(sweep)[0]:
        at = config_entry(run, x) if x else None
        group = groups.setdefault(label, ValueGroup(label, str(config_entry(run, "algo.name") or ""),
                                                    float(at) if isinstance(at, (int, float)) and at else None))
        try:
            summary = json.loads((run / "summary.json").read_text())
            rows = read_metrics(run / "metrics.csv")
            values = summary if source == "summary.json" else json.loads((run / source).read_text())
        except (OSError, ValueError):
            group.incomplete += 1
            continue
        if summary.get("status") != "completed":
            group.incomplete += 1
        elif all(key in values for key in keys):
            for key in keys:
                group.keyed.setdefault(key, []).append(float(values[key]))
        elif source == "summary.json" and rows and metric in rows[0]:
            group.keyed.setdefault(keys[0], []).append(curve_final([r[metric] for r in rows]))
        else:
            group.incomplete += 1
        group.values = group.keyed.get(keys[0], [])
    return groups


def value_report(sweep: Path, keys: str | list[str], metric: str, x: str | None, out: Path,
                 source: str = "summary.json", versus: str | None = None) -> str:
    """Each group's values of ``keys`` with Welch tests against the best group by the first key, or against the
    group whose label contains ``versus``."""
    keys = [keys] if isinstance(keys, str) else list(keys)
    groups = collect_values(sweep, keys, metric, x, source)
    if not groups:
        raise SystemExit(f"error: {sweep} holds no run directories (no */.hydra/overrides.yaml).")
    ordered = sorted(groups.values(), key=lambda g: (g.algo, g.x if g.x is not None else -math.inf, g.label))
    if versus is not None:
        ref = next((g for g in ordered if versus in g.label), None)
        if ref is None:
            raise SystemExit(f"error: no group of {sweep} has {versus!r} in its label (groups: "
                             f"{', '.join(g.label for g in ordered)}).")
    else:
        ref = max((g for g in ordered if g.values), key=lambda g: float(np.mean(g.values)), default=None)
    against = "best" if versus is None else ref.label
    rows = []
    for g in ordered:
        row = {"group": g.label, "algo": g.algo, **({x: "—" if g.x is None else f"{g.x:g}"} if x else {}),
               "runs": str(len(g.values)), "incomplete": str(g.incomplete)}
        for key in keys:
            mine, theirs = g.keyed.get(key, []), ref.keyed.get(key, []) if ref is not None else []
            p = welch_test(mine, theirs)[1] if ref is not None and g is not ref else math.nan
            row[key] = fmt_ci(mine)
            row[f"{key}: p vs {against}" if len(keys) > 1 else f"vs {against}: p"] = \
                "—" if g is ref or math.isnan(p) else f"{p:.3g}"
        rows.append(row)
    where = "summary.json" if source == "summary.json" else source
    text = (f"# Values: {sweep}\n\nEach run's {', '.join(f'`{k}`' for k in keys)} ({where})"
            + (f", or the final `{metric}` where it has none" if source == "summary.json" else "")
            + f"; mean [95% bootstrap CI] over runs; Welch t-test against the "
            f"{'best group' if versus is None else 'reference group'} ({ref.label if ref else '—'}).\n\n"
            + markdown(rows))
    write_text(out / "values.md", text)
    write_csv(out / "values.csv", rows)
    if x:
        plot_values(ordered, keys[0], x, out / "values.png")
    return text


def collect_methods(sweep: Path, stat: str) -> dict[str, dict[int, dict[str, list[float]]]]:
    """Per group (as :func:`collect`), per seed: each compared method's per-session ``stat`` (a LeCTR run's
    ``per_session``); runs that did not complete are left out."""
    groups: dict[str, dict[int, dict[str, list[float]]]] = {}
    for run, label in labelled_runs(sweep)[0]:
        try:
            summary = json.loads((run / "summary.json").read_text())
        except (OSError, ValueError):
            continue
        per_session = summary.get("per_session", {})
        if summary.get("status") == "completed" and "lectr" in per_session:
            seeds = groups.setdefault(label, {})
            seeds[int(summary.get("seed", len(seeds)))] = {m: v[stat] for m, v in per_session.items() if stat in v}
    return groups


def methods_report(sweep: Path, stat: str, out: Path) -> str:
    """LeCTR against every method it was meta-tested beside: per meta-training seed and pooled over seeds, mean
    [95% bootstrap CI] over the held-out sessions and two-sided Welch tests of LeCTR vs the method; ``beats in every
    seed`` counts the seeds where LeCTR is above with p < 0.05 (``methods.md``, ``methods.csv``, ``methods.png``)."""
    groups = collect_methods(sweep, stat)
    if not groups:
        raise SystemExit(f"error: {sweep} holds no completed LeCTR runs (summary.json with per_session).")
    text, rows = [f"# LeCTR vs the methods beside it: {sweep}", "",
                  f"Per-session `{stat}` on held-out meta-test sessions; mean [95% bootstrap CI]; p: two-sided "
                  "Welch test of LeCTR vs the method (per seed over its sessions; pooled over every seed's "
                  "sessions); `beats` = seeds where LeCTR is higher with p < 0.05.", ""], []
    for label, seeds in groups.items():
        order = sorted(seeds)
        methods = list(dict.fromkeys(m for s in order for m in seeds[s]))
        table = []
        for m in methods:
            row = {"group": label, "method": m}
            beats = 0
            for s in order:
                a, b = seeds[s]["lectr"], seeds[s].get(m, [])
                _, p = welch_test(a, b) if m != "lectr" else (math.nan, math.nan)
                beats += int(p < 0.05 and np.mean(a) > np.mean(b))
                row[f"seed {s}"] = fmt_ci(b) + ("" if math.isnan(p) else f" (p = {p:.2g})")
            pooled_a = [x for s in order for x in seeds[s]["lectr"]]
            pooled_b = [x for s in order for x in seeds[s].get(m, [])]
            _, p = welch_test(pooled_a, pooled_b) if m != "lectr" else (math.nan, math.nan)
            row["pooled"] = fmt_ci(pooled_b) + ("" if math.isnan(p) else f" (p = {p:.2g})")
            row["sessions"] = str(len(pooled_b))
            row["beats"] = "—" if m == "lectr" else f"{beats}/{len(order)}"
            table.append(row)
        rows += table
        text += [f"## {label}", "", markdown([{k: v for k, v in r.items() if k != "group"} for r in table])]
    write_text(out / "methods.md", "\n".join(text))
    write_csv(out / "methods.csv", rows)
    plot_methods(groups, stat, out / "methods.png")
    return "\n".join(text)


def plot_methods(groups: dict, stat: str, path: Path) -> None:
    """Pooled mean [95% CI] of every method, a panel per group."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(groups), 1, figsize=(7.0, 2.6 * len(groups)), squeeze=False)
    for ax, (label, seeds) in zip(axes[:, 0], groups.items(), strict=True):
        methods = list(dict.fromkeys(m for s in seeds.values() for m in s))
        stats = [bootstrap_ci([x for s in seeds.values() for x in s.get(m, [])]) for m in methods]
        mean = np.array([m for m, _, _ in stats])
        err = np.array([[m - lo for m, lo, _ in stats], [hi - m for m, _, hi in stats]])
        ax.barh(range(len(methods)), mean, xerr=err, capsize=3,
                color=["tab:red" if m == "lectr" else "tab:gray" for m in methods])
        ax.set_yticks(range(len(methods)), methods, fontsize=8)
        ax.invert_yaxis()
        ax.set_title(f"{label} ({len(seeds)} seeds)", fontsize=9)
        ax.set_xlabel(stat)
        ax.grid(alpha=0.3, axis="x")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_values(groups: list[ValueGroup], key: str, x: str, path: Path) -> None:
    """Mean [95% CI] of the value against ``x``: a line per algorithm; groups without ``x`` as bands."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    lines: dict[str, list[tuple[float, float, float, float]]] = {}
    xs = [g.x for g in groups if g.x is not None and g.values]
    for g in groups:
        if not g.values:
            continue
        mean, lo, hi = bootstrap_ci(g.values)
        if g.x is None:
            span = (min(xs), max(xs)) if xs else (0, 1)
            ax.fill_between(span, lo, hi, alpha=0.2)
            ax.plot(span, [mean, mean], label=f"{g.algo or g.label} (n={len(g.values)})")
        else:
            lines.setdefault(g.algo or g.label, []).append((g.x, mean, lo, hi))
    for algo, points in lines.items():
        points.sort()
        px, mean, lo, hi = (np.array(v) for v in zip(*points, strict=True))
        ax.errorbar(px, mean, yerr=[mean - lo, hi - mean], marker="o", capsize=3, label=algo)
    ax.set_xlabel(x)
    ax.set_ylabel(key)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def report(sweep: Path, metric: str = "eval_return", out: Path | None = None, also: tuple[str, ...] = (),
           reach: float | None = None) -> str:
    out = out or sweep
    out.mkdir(parents=True, exist_ok=True)
    groups, common = collect(sweep, metric, tuple(also))
    if not groups:
        raise SystemExit(f"error: {sweep} holds no run directories (no */.hydra/overrides.yaml).")
    table, tests = table_rows(groups), test_rows(groups)
    text = (f"# Report: {sweep}\n\nCommon to all runs: `{' '.join(common) or '(nothing)'}`\n\nMetric: `{metric}`; AUC = mean over the curve, final = mean of the last 10% of "
            "evaluations; mean [95% bootstrap CI] over seeds.\n\n" + markdown(table)
            + "\n## Pairwise Welch t-tests (two-sided)\n\n" + markdown(tests))
    if reach is not None:
        rows, level = reach_rows(groups, reach)
        text += f"\n## Time to reach the best group's level\n\n{level}\n\n" + markdown(rows)
    write_text(out / "report.md", text)
    write_csv(out / "report.csv", table)
    write_csv(out / "tests.csv", tests)
    plot(groups, metric, out / "curves.png")
    return text


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("sweep", type=Path, help="a multirun directory (outputs/multirun/<date>/<time>)")
    parser.add_argument("--metric", default="eval_return", help="metrics.csv column to report")
    parser.add_argument("--also", nargs="*", default=[], metavar="COLUMN",
                        help="further metrics.csv columns whose final values join the table")
    parser.add_argument("--out", type=Path, default=None, help="where to write the report (default: the sweep dir)")
    parser.add_argument("--reach", type=float, default=None, metavar="F",
                        help="also report when each run first gets F (e.g. 0.95) of the way from the start to the "
                             "best group's final value")
    parser.add_argument("--value", default=None, nargs="+", metavar="KEY",
                        help="report each run's summary.json KEY (a search's returned value; else the final --metric); "
                             "several keys: a column each")
    parser.add_argument("--file", default="summary.json", metavar="NAME",
                        help="with --value: read the keys from this JSON file of each run instead (e.g. deployed.json)")
    parser.add_argument("--versus", default=None, metavar="LABEL",
                        help="with --value: Welch tests against the group whose label contains LABEL (default: the "
                             "best group)")
    parser.add_argument("--x", default=None, metavar="CONFIG_KEY",
                        help="with --value: plot it against this numeric config entry (e.g. env.discretize)")
    parser.add_argument("--methods", nargs="?", const="auc_return", default=None, metavar="STAT",
                        help="LeCTR runs: every compared method per seed and pooled, Welch tests against LeCTR "
                             "(per-session STAT, default auc_return; methods.md)")
    parser.add_argument("--tasks", action="store_true",
                        help="per-task table of task-family runs and their specialists (env=multitask; tasks.md)")
    args = parser.parse_args(argv)
    if not args.sweep.is_dir():
        raise SystemExit(f"error: {args.sweep} is not a directory.")
    if args.tasks:
        out = args.out or args.sweep
        out.mkdir(parents=True, exist_ok=True)
        print(task_report(args.sweep, out))
        return
    if args.methods:
        out = args.out or args.sweep
        out.mkdir(parents=True, exist_ok=True)
        print(methods_report(args.sweep, args.methods, out))
        return
    if args.value:
        out = args.out or args.sweep
        out.mkdir(parents=True, exist_ok=True)
        print(value_report(args.sweep, args.value, args.metric, args.x, out, args.file, args.versus))
        return
    print(report(args.sweep, args.metric, args.out, tuple(args.also), args.reach))


if __name__ == "__main__":
    main()
