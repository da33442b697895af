"""experiments/bench.py: every subcommand runs in-process at its smallest size and prints its table (the columns the
docs/benchmarks.md tables come from, one line per row, positive rates); each takes only its own options."""

from __future__ import annotations

import math
import sys
from importlib.machinery import PathFinder
from pathlib import Path

import pytest
from conftest import ROOT

sys.path.insert(0, str(ROOT / "experiments"))
import bench  # noqa: E402

from experiments.benchmarks.external import SLOWED_VIEW  # noqa: E402

QUICK = ["--seconds", "0", "--repeats", "1"]
# subcommand -> (smallest arguments, the table's columns, the columns that must be positive rates)
CASES = {
    "envs": (["--batches", "1", "--min-calls", "2", *QUICK],
             ["env", "batch", "steps_per_s", "pettingzoo_steps_per_s", "ratio"], ["steps_per_s", "pettingzoo_steps_per_s"]),
    "quadrotor": (["--worlds", "1", "--min-calls", "1", *QUICK],
                  ["env", "batch", "vehicle_steps_per_s", "per_world_mjdata_vehicle_steps_per_s", "ratio",
                   "per_world_mj_step_only", "decision_epochs_per_s"], ["vehicle_steps_per_s", "decision_epochs_per_s"]),
    "memory": (["--batch", "1024", "--steps", "102"], ["env", "batch", "state_mb", "step_tensordict_mb", "rss_after_100_mb",
                                    "rss_after_102_mb", "rss_growth_mb"], ["state_mb", "step_tensordict_mb"]),
    "distill": (["--sessions", "1", "2", "--min-calls", "2", *QUICK],
                ["sessions", "trace_length", "batch_size", "ms_per_update", "updates_per_s", "traces_per_s_per_session",
                 "traces_per_s_total"], ["updates_per_s", "traces_per_s_total"]),
    "advising": (["--batches", "2", "--min-calls", "2", *QUICK], ["algo", "B", "steps_per_s", "cost_vs_no_teaching"],
                 ["steps_per_s"]),
    "fsc": (["--batches", "1000", "--controllers", "4", "--runs", "1", "--min-calls", "1", *QUICK],
            ["what", "case", "size", "per_s", "unit", "seconds"], ["per_s", "seconds"]),
    "hbni": (["--batches", "2", "--classes", "3", "--draws", "4", "--min-calls", "1", *QUICK],
             ["what", "classes", "streams", "frames_per_s", "us_per_update"], ["us_per_update"]),
    "external": (["--min-calls", "2", *QUICK],
                 ["env", "adapter", "batch", "raw_steps_per_s", "wrapped_steps_per_s", "overhead"],
                 ["raw_steps_per_s", "wrapped_steps_per_s"]),
}
SLOW_CASES = {  # whole training runs, worker processes, a Ray instance, launcher subprocesses
    "train": (["--grids", "4", "--seeds", "1", "--seconds", "1", "--algo", "batch_size=8"],
              ["env", "grid", "config", "target_return", "seeds", "frames_per_s", "updates_per_s", "plateau_return",
               "seconds_to_target", "frames_to_target", "reached", "anchor_frames_per_s", "anchor_updates_per_s",
               "anchor_seconds_to_target", "anchor_plateau_return"], ["frames_per_s"]),
    "sweep": (["--grids", "3", "--seeds", "2", "--frames", "100", "--sample", "1"],
              ["algo", "grid", "runs", "frames", "one_at_a_time_s", "batched_s", "speedup", "updates_per_s_alone",
               "updates_per_s_per_session", "updates_per_s_total", "traces_per_s_total", "MB_per_session",
               "paper_budget_h_alone", "paper_budget_h_batched"], ["one_at_a_time_s", "batched_s", "speedup"]),
    "driving": (["--scenarios", "intersection", "--min-calls", "1", *QUICK], ["env", "how", "steps_per_s", "raw_steps_per_s", "vs_raw"],
                ["steps_per_s", "raw_steps_per_s"]),
    "workers": (["--workers", "0", "--envs", "dectl mast view + 5 ms CPU per step", "--min-calls", "2", *QUICK], ["env", "batch", "workers", "steps_per_s", "speedup"], ["steps_per_s"]),
    "lectr": (["--cases", "main job", "--overrides", "budget=smoke"],
              ["job", "session_steps_per_s", "meta_training_s", "wall_s", "test_sessions", "methods", "peak_rss_mb"],
              ["session_steps_per_s", "wall_s", "peak_rss_mb"]),
    "launchers": (["--jobs", "1", "--launchers", "basic"],  # joblib and Ray sweeps: tests/test_launchers.py
                  ["launcher", "jobs", "completed", "wall_s", "s_per_job", "overhead_per_job_s"], ["wall_s"]),
}
ALL = {**CASES, **SLOW_CASES}


def printed_table(out: str, columns: list[str]) -> list[list[str]]:
    """The cells of the table whose header names ``columns``, one list per printed row."""
    lines = out.splitlines()
    (start,) = [i for i, line in enumerate(lines) if [c.strip() for c in line.split("|")] == columns]
    assert set(lines[start + 1]) <= {"-", "|"}, "a rule under the header"
    return [[c.strip() for c in line.split("|")] for line in lines[start + 2:] if line.count("|") == len(columns) - 1]


@pytest.mark.parametrize("what", [*CASES, *(pytest.param(w, marks=pytest.mark.slow) for w in SLOW_CASES)])
def test_every_subcommand_prints_its_table(what, capsys, tmp_path):
    argv, columns, rates = ALL[what]
    rows = bench.main([what, *argv, "--json", str(tmp_path / "rows.json")])
    out = capsys.readouterr().out
    assert rows and len(printed_table(out, columns)) == len(rows)
    for row in rows:
        assert [k for k in columns if k not in row] == [] or what == "sweep"  # sweep's total row has its own keys
        for key in rates:
            assert key not in row or (math.isfinite(row[key]) and row[key] > 0), (key, row)
    assert (tmp_path / "rows.json").read_text().startswith("[")
    if what == "launchers":
        assert [(r["launcher"], r["completed"]) for r in rows] == [("basic", 1)]
    if what == "envs":
        assert {r["env"] for r in rows} == {"mast", "mamt", "repeated_game", "hallway", "room", "dectiger",
                                            "recycling", "namo", "nuclear", "relief", "classifier_streams"}


def test_every_subcommand_has_a_case_here():
    subparsers = next(a for a in bench.parser()._actions if a.dest == "what")
    assert set(subparsers.choices) == set(ALL)


@pytest.mark.parametrize("argv", [["memory", "--batches", "1"], ["sweep", "--seconds", "1"], ["launchers", "--device", "cpu"],
                                  ["envs", "--worlds", "1"], ["train", "--repeats", "1"]])
def test_a_subcommand_refuses_another_ones_options(argv, capsys):
    with pytest.raises(SystemExit) as exit_:
        bench.main(argv)
    assert exit_.value.code == 2 and "unrecognized arguments" in capsys.readouterr().err


def test_the_flat_spellings_still_name_their_benchmark():
    assert bench.spelled_as_before(["train", "--sweep", "--sweep-frames", "5000", "--threads", "1"]) == [
        "sweep", "--frames", "5000", "--threads", "1"]
    assert bench.spelled_as_before(["train", "--distill", "--distill-sessions", "1"]) == ["distill", "--sessions", "1"]
    assert bench.spelled_as_before(["memory", "--memory-steps", "200"]) == ["memory", "--steps", "200"]
    assert bench.spelled_as_before(["train", "--train-seconds", "9"]) == ["train", "--seconds", "9"]
    args = bench.parser().parse_args(bench.spelled_as_before(["train", "--sweep", "--sweep-grids", "3", "4"]))
    assert args.run is bench.bench_sweep and args.grids == [3, 4]


def test_the_slow_simulator_stand_in_resolves_from_the_project_root_alone():
    """A Ray actor gets the project root on its path, not experiments/: the factory's module must be found there."""
    module, _, name = SLOWED_VIEW.partition(":")
    path, spec = [str(ROOT)], None
    for part in module.split("."):
        spec = PathFinder.find_spec(part, path)
        assert spec is not None, f"{part} of {module} is not found from {path}"
        path = spec.submodule_search_locations
    assert spec.origin == str(ROOT / "experiments" / "benchmarks" / "external.py")
    assert f"def {name}(" in Path(spec.origin).read_text()
