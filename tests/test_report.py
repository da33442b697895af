"""report.py on synthetic sweeps, and the statistics it uses (docs/SPEC.md §3.6)."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest
from conftest import run_cli, smoke_config

from dectl.stats import bootstrap_ci, curve_auc, curve_final, welch_test


def write_run(path, overrides, seed, curve, status="completed"):
    (path / ".hydra").mkdir(parents=True)
    (path / ".hydra" / "overrides.yaml").write_text("\n".join(f"- {o}" for o in [*overrides, f"seed={seed}"]))
    lines = ["frames,episodes,wall_time_s,eval_return,eval_success"]
    lines += [f"{i * 100},{i},{i * 0.1},{v},{min(v, 1.0)}" for i, v in enumerate(curve)]
    (path / "metrics.csv").write_text("\n".join(lines) + "\n")
    if status:
        (path / "summary.json").write_text(json.dumps({"status": status, "seed": seed,
                                                       "final_success": curve[-1]}))


@pytest.fixture
def sweep(tmp_path):
    rng = np.random.default_rng(0)
    job = 0
    for algo, level in (("good", 0.8), ("bad", 0.2)):
        for seed in range(10):
            curve = list(np.clip(np.linspace(0, level, 20) + rng.normal(0, 0.05, 20), 0, 1))
            write_run(tmp_path / str(job), [f"algo={algo}", "env=hallway"], seed, curve)
            job += 1
    write_run(tmp_path / str(job), ["algo=good", "env=hallway"], 10, [0.1, 0.2], status=None)  # crashed job
    (tmp_path / str(job + 1)).mkdir()  # a job that never started
    return tmp_path


def test_report_groups_by_overrides_without_seed_and_tests_the_difference(sweep):
    proc = run_cli("report.py", str(sweep), cwd=sweep)
    assert proc.returncode == 0, proc.stderr
    summary_table = proc.stdout.split("## Pairwise")[0]
    rows = {r.split("|")[1].strip(): r for r in summary_table.splitlines() if r.startswith("| algo=")}
    assert set(rows) == {"algo=good", "algo=bad"}
    good = [c.strip() for c in rows["algo=good"].split("|")]
    assert good[2] == "10" and good[3] == "1", "10 seeds, one incomplete job"
    assert "env=hallway" in proc.stdout.split("Common to all runs:")[1].splitlines()[0]
    tests = (sweep / "tests.csv").read_text().splitlines()
    assert any("algo=good" in t and ",auc," in t and "A > B" in t for t in tests)
    for name in ("report.md", "report.csv", "curves.png"):
        assert (sweep / name).stat().st_size > 0


def test_also_adds_the_final_value_of_another_column(sweep):
    proc = run_cli("report.py", str(sweep), "--metric", "eval_return", "--also", "eval_success", cwd=sweep)
    assert proc.returncode == 0, proc.stderr
    header = next(r for r in proc.stdout.splitlines() if r.startswith("| group"))
    assert "final eval_success" in header
    good = next(r for r in proc.stdout.splitlines() if r.startswith("| algo=good"))
    mean = float(good.split("|")[-2].split()[0])
    assert 0.7 < mean <= 0.9  # the last 10% of curves rising to 0.8


def test_report_of_an_empty_directory_is_a_clear_error(tmp_path):
    proc = run_cli("report.py", str(tmp_path), cwd=tmp_path)
    assert proc.returncode != 0 and "holds no run directories" in proc.stderr


def test_auc_and_final_follow_the_definitions():
    curve = list(range(20))
    assert curve_auc(curve) == pytest.approx(9.5)
    assert curve_final(curve) == pytest.approx(18.5)  # the last 10% = last 2 evaluations
    assert curve_final([3.0]) == 3.0


def test_bootstrap_ci_covers_the_true_mean_about_95_percent_of_the_time():
    rng = np.random.default_rng(1)
    hits = 0
    for i in range(200):
        _, lo, hi = bootstrap_ci(rng.normal(1.0, 1.0, 30), resamples=2000, seed=i)
        hits += lo <= 1.0 <= hi
    assert 0.88 <= hits / 200 <= 0.99


def test_welch_test_separates_different_means_and_not_equal_ones():
    rng = np.random.default_rng(2)
    _, p_diff = welch_test(rng.normal(0, 1, 20), rng.normal(1.5, 2, 20))
    _, p_same = welch_test(rng.normal(0, 1, 20), rng.normal(0, 3, 20))
    assert p_diff < 0.05 and p_same > 0.05
    assert np.isnan(welch_test([1.0], [2.0, 3.0])[1])


def test_lectr_runs_count_every_meta_test_session_as_a_sample(tmp_path):
    for job, (cost, advice) in enumerate(((0.0, [90.0, 100.0, 110.0]), (1.0, [5.0, 10.0, 15.0]))):
        write_run(tmp_path / str(job), ["algo=lectr", f"algo.cost={cost}"], 0, [0.1, 0.5, 0.9])
        summary = {"status": "completed", "seed": 0, "final_success": 0.9, "per_session": {"lectr": {
            "auc_return": [0.4, 0.5, 0.6], "final_return": [0.8, 0.9, 1.0], "advice_given": advice}}}
        (tmp_path / str(job) / "summary.json").write_text(json.dumps(summary))
    proc = run_cli("report.py", str(tmp_path), cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    table = proc.stdout.split("## Pairwise")[0].splitlines()
    rows = {r.split("|")[1].strip(): [c.strip() for c in r.split("|")] for r in table if r.startswith("| algo.cost")}
    header = [c.strip() for c in next(r for r in table if r.startswith("| group")).split("|")]
    free, costly = rows["algo.cost=0.0"], rows["algo.cost=1.0"]
    assert free[header.index("sessions")] == "3"
    assert free[header.index("advice exchanged")].startswith("100.000")
    assert costly[header.index("advice exchanged")].startswith("10.000")
    assert free[header.index("auc")].startswith("0.500")  # the per-session AUCs, not the one seed's curve


def test_the_methods_report_tests_lectr_against_each_method_per_seed_and_pooled(tmp_path):
    rng = np.random.default_rng(1)
    shift = {"lectr": 0.0, "close": -0.01, "far": -0.5}
    for seed in range(3):
        write_run(tmp_path / str(seed), ["algo=lectr"], seed, [0.1, 0.5])
        per_session = {m: {"auc_return": list(0.8 + d + rng.normal(0, 0.05, 100))} for m, d in shift.items()}
        summary = {"status": "completed", "seed": seed, "per_session": per_session}
        (tmp_path / str(seed) / "summary.json").write_text(json.dumps(summary))
    proc = run_cli("report.py", str(tmp_path), "--methods", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    rows = {r["method"]: r for r in csv.DictReader(open(tmp_path / "methods.csv"))}
    assert rows["far"]["beats"] == "3/3" and rows["close"]["beats"] in ("0/3", "1/3")
    assert rows["far"]["sessions"] == "300" and "p = " in rows["far"]["seed 2"]
    pooled = [float(x) for x in (rows["lectr"]["pooled"].split(" ")[0], rows["far"]["pooled"].split(" ")[0])]
    assert pooled[0] - pooled[1] == pytest.approx(0.5, abs=0.02)
    assert (tmp_path / "methods.png").stat().st_size > 0


@pytest.mark.slow
def test_the_task_report_sets_family_runs_beside_their_specialists(tmp_path):
    """Two distill jobs with the same specialists (arms of a sweep) and a simultaneous learner: per task one row per
    policy, each specialist counted once, and the per-task figure."""
    import shutil

    from runtime.config import validate
    from runtime.run import run_experiment

    family = {"name": "multitask", "tasks": [{"name": "mast", "grid": 3}, {"name": "mast", "grid": 3, "wrap": True}]}
    small = {"num_envs": 4, "batch_size": 8, "buffer_episodes": 16, "warmup_episodes": 2}
    sweep = tmp_path / "sweep"
    for job, algo in (("0", {"name": "distill", "store_episodes": 4, "specialist": {"name": "dec_hdrqn", **small}}),
                      ("1", {"name": "dec_hdrqn", **small})):
        run_experiment(validate(smoke_config(family, algo)), sweep / job)
        (sweep / job / ".hydra").mkdir(exist_ok=True)
        (sweep / job / ".hydra" / "overrides.yaml").write_text(f"- algo={algo['name']}\n")
    shutil.copytree(sweep / "0", sweep / "2")
    (sweep / "2" / ".hydra" / "overrides.yaml").write_text("- algo=distill\n- algo.loss=nll\n")
    proc = run_cli("report.py", str(sweep), "--tasks", "--out", str(tmp_path), cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    text = proc.stdout
    rows = list(csv.DictReader(open(tmp_path / "tasks.csv")))
    assert [(r["task"], r["policy"]) for r in rows][:4] == [
        ("wrap=False", "algo=distill"), ("wrap=False", "algo=dec_hdrqn"), ("wrap=False", "algo.loss=nll algo=distill"),
        ("wrap=False", "specialist (own task)")]
    assert {r["seeds"] for r in rows} == {"1"}, "the specialists of the two distill arms are one run each"
    assert "Welch t-tests per task" in text and (tmp_path / "tasks.png").stat().st_size > 0


def test_the_value_report_reads_each_runs_returned_value_and_plots_it_against_a_config_entry(tmp_path):
    """Searches report their summary's value; a learner without one its final --metric; --x reads the config."""
    rng = np.random.default_rng(1)
    job = 0
    for arm, algo, d, level in (("g2", "gdice", 2, 0.7), ("g4", "gdice", 4, 0.5), ("e", "epscko", 0, 0.9),
                                ("q", "dec_hdrqn", 0, 0.3)):
        for seed in range(5):
            run = tmp_path / str(job)
            write_run(run, [f"arm={arm}"], seed, [0.1, level])
            value = level + rng.normal(0, 0.01)
            summary = {"status": "completed", "seed": seed, **({} if algo == "dec_hdrqn" else {"value": value})}
            (run / "summary.json").write_text(json.dumps(summary))
            (run / ".hydra" / "config.yaml").write_text(f"algo:\n  name: {algo}\nenv:\n  discretize: {d}\n")
            job += 1
    result = run_cli("report.py", str(tmp_path), "--value", "value", "--metric", "eval_return", "--x",
                     "env.discretize", cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    rows = {r["group"]: r for r in csv.DictReader((tmp_path / "values.csv").open())}
    assert rows["arm=g2"]["env.discretize"] == "2" and rows["arm=e"]["env.discretize"] == "—"
    assert abs(float(rows["arm=e"]["value"].split()[0]) - 0.9) < 0.02 and rows["arm=e"]["vs best: p"] == "—"
    assert rows["arm=q"]["value"].startswith("0.300")  # no summary value: the final of eval_return (0.3, twice)
    assert float(rows["arm=g4"]["vs best: p"]) < 1e-6
    assert (tmp_path / "values.png").is_file() and "Welch t-test against the best group (arm=e)" in \
        (tmp_path / "values.md").read_text()


def test_the_value_report_reads_several_keys_of_a_runs_file_against_a_named_group(tmp_path):
    """--file: the keys come from each run's JSON file (C13's deployed.json); a run without it is incomplete;
    --versus: the Welch tests are against the named group, not the best one."""
    rng = np.random.default_rng(2)
    job = 0
    for arm, value, rate in (("main", 1.0, 0.8), ("other", 2.0, 0.8), ("bad", 0.0, 0.2)):
        for seed in range(6):
            run = tmp_path / str(job)
            write_run(run, [f"arm={arm}"], seed, [0.1, 0.2])
            (run / "summary.json").write_text(json.dumps({"status": "completed", "seed": seed, "value": 99.0}))
            if not (arm == "bad" and seed == 0):
                (run / "deployed.json").write_text(json.dumps({"value": value + rng.normal(0, 0.01),
                                                               "correct_rate": rate + rng.normal(0, 0.01)}))
            job += 1
    result = run_cli("report.py", str(tmp_path), "--value", "value", "correct_rate", "--file", "deployed.json",
                     "--versus", "main", cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    rows = {r["group"]: r for r in csv.DictReader((tmp_path / "values.csv").open())}
    assert rows["arm=other"]["value"].startswith("2.00"), "the file's value, not the summary's 99"
    assert rows["arm=main"]["value: p vs arm=main"] == "—" and float(rows["arm=other"]["value: p vs arm=main"]) < 1e-6
    assert float(rows["arm=other"]["correct_rate: p vs arm=main"]) > 0.01, "same rate"
    assert float(rows["arm=bad"]["correct_rate: p vs arm=main"]) < 1e-6
    assert rows["arm=bad"]["runs"] == "5" and rows["arm=bad"]["incomplete"] == "1"
    missing = run_cli("report.py", str(tmp_path), "--value", "value", "--versus", "nowhere", cwd=tmp_path)
    assert missing.returncode != 0 and "no group" in missing.stderr
