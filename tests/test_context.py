"""The runtime's one output layer (dectl/context.py): a child run's directory is written through its parent's
context, and resumes with it."""

from __future__ import annotations

import json

import yaml

from dectl.context import RunContext
from dectl.outputs import read_metrics

CONFIG, OVERRIDES = {"algo": {"name": "dec_hdrqn", "beta": 0.2}, "seed": 3, "seeds": 1}, ["algo.beta=0.2", "seed=3"]


def child_table(ctx: RunContext):
    return ctx.child_run("beta=0.2,seed=3", CONFIG, OVERRIDES).table("metrics.csv", ["frames", "eval_return"])


def test_a_child_run_holds_the_config_and_overrides_of_the_run_it_equals(tmp_path):
    ctx = RunContext(tmp_path, progress=False, fields={"algo": "dec_hdrqn", "seed": 0})
    child = ctx.child_run("beta=0.2,seed=3", CONFIG, OVERRIDES)
    hydra = tmp_path / "beta=0.2,seed=3" / ".hydra"
    assert yaml.safe_load((hydra / "config.yaml").read_text()) == CONFIG
    assert yaml.safe_load((hydra / "overrides.yaml").read_text()) == OVERRIDES
    child.finish({"seed": 3, "final_return": 0.5})
    summary = json.loads((child.path / "summary.json").read_text())
    assert (summary["status"], summary["algo"], summary["seed"], summary["final_return"]) == ("completed", "dec_hdrqn",
                                                                                             3, 0.5)
    assert "torch" in summary["versions"]


def test_a_child_runs_table_is_cut_back_to_the_parents_checkpoint_on_resume(tmp_path):
    ctx = RunContext(tmp_path, progress=False)
    table = child_table(ctx)
    for frames in (0, 100):
        ctx.write(table, {"frames": frames, "eval_return": 0.0}, frames)
    ctx.save_checkpoint({"frames": 100})
    ctx.write(table, {"frames": 200, "eval_return": 1.0}, 200)  # after the checkpoint: a kill loses it
    resumed = child_table(RunContext(tmp_path, progress=False, resume=True))
    assert resumed.rows == 2
    assert [r["frames"] for r in read_metrics(tmp_path / "beta=0.2,seed=3" / "metrics.csv")] == [0.0, 100.0]
    fresh = child_table(RunContext(tmp_path, progress=False))  # a new run in the same directory starts anew
    assert fresh.rows == 0 and read_metrics(fresh.path) == []
