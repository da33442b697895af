"""The training loop: collect, learn, evaluate, log, checkpoint (ARCHITECTURE.md "One run's outputs").

Transitions come from a TorchRL ``Collector`` over the batched training environment with the algorithm's exploring
policy: one batch is one joint step of all B episodes, handed to ``algo.learn`` as [B] transitions. Every
``budget.eval_every`` frames the greedy policy is evaluated on M batched episodes and a row is appended to
``metrics.csv``; every ``budget.checkpoint_every`` frames an atomic checkpoint holds the algorithm, the environments'
episode state and RNG, the collector's carried step (current observation and recurrent state), the counters and the
metrics row count, so ``resume`` continues exactly where the checkpoint was taken and drops any ``metrics.csv`` rows
written after it. (A collector's own ``state_dict`` does not hold in-flight episodes, hence the carried step is
saved and restored here.)
"""

from __future__ import annotations

import csv
import json
import math
import platform
import time
from collections import defaultdict
from importlib import metadata
from pathlib import Path

import torch
from tensordict import TensorDictBase
from torchrl.collectors import Collector
from tqdm.auto import tqdm

from dectl import checkpoint
from dectl.config import Experiment
from dectl.evaluation import evaluate
from dectl.loggers import make_logger
from dectl.stats import curve_auc, curve_final
from envs import make_env
from envs.base import GROUP

EVAL_SEED_OFFSET = 1_000_003
BASE_COLUMNS = (
    "frames", "episodes", "wall_time_s", "eval_return", "eval_discounted_return", "eval_success", "eval_length",
    "train_return", "train_success",
)


class MetricsFile:
    """``metrics.csv``: one row per evaluation, flushed as written; truncatable to a checkpoint's row count."""

    def __init__(self, path: Path, columns: list[str]):
        self.path, self.columns = path, columns

    def create(self) -> None:
        with open(self.path, "w", newline="") as f:
            csv.writer(f).writerow(self.columns)

    def truncate(self, rows: int) -> None:
        if not self.path.is_file():
            self.create()
            return
        with open(self.path, newline="") as f:
            lines = list(csv.reader(f))
        with open(self.path, "w", newline="") as f:
            csv.writer(f).writerows([self.columns] + lines[1 : rows + 1])

    def append(self, row: dict[str, float]) -> None:
        with open(self.path, "a", newline="") as f:
            csv.writer(f).writerow([_fmt(row.get(c, math.nan)) for c in self.columns])
            f.flush()

    def read(self) -> list[dict[str, float]]:
        return read_metrics(self.path)


def _fmt(value) -> str:
    if isinstance(value, float):
        return repr(round(value, 8)) if math.isfinite(value) else "nan"
    return str(value)


def read_metrics(path: Path) -> list[dict[str, float]]:
    with open(path, newline="") as f:
        return [{k: float(v) if v not in ("", None) else math.nan for k, v in row.items()} for row in csv.DictReader(f)]


def versions() -> dict[str, str]:
    out = {"python": platform.python_version()}
    for pkg in ("dectl", "torch", "torchrl", "tensordict", "hydra-core", "pettingzoo"):
        try:
            out[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            out[pkg] = "not installed"
    return out


def summarize(rows: list[dict[str, float]]) -> dict[str, float]:
    """AUC (mean over the curve) and final (mean of the last 10%) of each evaluation metric (SPEC.md §3.6)."""
    out = {}
    extra = [(k, k.removeprefix("eval_")) for k in (rows[0] if rows else {})
             if k.startswith("eval_") and k not in BASE_COLUMNS]  # a domain's own metrics
    for key, name in (("eval_return", "return"), ("eval_discounted_return", "discounted_return"),
                      ("eval_success", "success"), *extra):
        values = [r[key] for r in rows]
        out[f"final_{name}"] = curve_final(values)
        out[f"auc_{name}"] = curve_auc(values)
    return out


def plot_curve(rows: list[dict[str, float]], path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    frames = [r["frames"] for r in rows]
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.2))
    panels = (("eval_return", "greedy return"), ("eval_discounted_return", "greedy discounted return"),
              ("eval_success", "greedy success"))
    for ax, (key, label) in zip(axes, panels, strict=True):
        ax.plot(frames, [r[key] for r in rows], marker=".")
        ax.set_xlabel("frames")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def make_collector(env, policy) -> Collector:
    """A collector that yields one joint step of all of ``env``'s batched episodes per batch ([B, 1])."""
    return Collector(env, policy, frames_per_batch=env.batch_size.numel(), total_frames=-1, track_traj_ids=False,
                     return_same_td=True, trust_policy=True)


def carried_step(collector: Collector) -> TensorDictBase:
    """The step the collector hands its policy next (TorchRL keeps it as the collector's carrier)."""
    return collector._carrier


def restore_carried_step(collector: Collector, saved: dict) -> None:
    """Put a checkpoint's carried step (``TensorDict.to_dict()``) back into a freshly built collector."""
    collector._carrier.update(saved)


class Trainer:
    def __init__(self, exp: Experiment, run_dir: Path, run_name: str = "run"):
        self.exp, self.run_dir, self.run_name = exp, Path(run_dir), run_name
        self.device = exp.device()
        seed = exp.top.seed
        torch.manual_seed(seed)
        self.algo = exp.algorithm(exp.algo, exp.info, self.device, seed)
        self.env = make_env(exp.env, num_envs=self.algo.num_envs, device=self.device, seed=seed)
        self.eval_env = make_env(exp.env, num_envs=exp.budget.eval_episodes, device=self.device,
                                 seed=seed + EVAL_SEED_OFFSET)
        self.eval_seed = seed + EVAL_SEED_OFFSET
        self.metrics = MetricsFile(self.run_dir / "metrics.csv",
                                   list(BASE_COLUMNS) + list(getattr(self.eval_env, "eval_metric_keys", ()))
                                   + list(self.algo.metric_keys))
        self.ckpt_path = self.run_dir / "checkpoints" / "last.pt"
        self.sessions = int(getattr(exp.algo, "sessions", 1))
        self.session_returns: list[list[float]] = []  # per evaluation, the greedy return of each session
        B = self.algo.num_envs
        self.c = {  # counters and running sums: everything here goes into the checkpoint
            "frames": 0, "episodes": 0, "rows": 0, "wall_time_s": 0.0,
            "next_eval": 0, "next_checkpoint": exp.budget.checkpoint_every,
        }
        self.ep_return = torch.zeros(B, device=self.device)
        self.ep_success = torch.zeros(B, dtype=torch.bool, device=self.device)
        self._reset_window()

    def _reset_window(self):
        self.win_return = torch.zeros((), device=self.device)
        self.win_success = torch.zeros((), device=self.device)
        self.win_episodes = torch.zeros((), device=self.device)
        self.learn_sums: dict[str, float] = defaultdict(float)
        self.learn_counts: dict[str, int] = defaultdict(int)

    # ------------------------------------------------------------ checkpoints
    def _state(self, td) -> dict:
        return {
            "algo": self.algo.state_dict(),
            "env": self.env.episode_state() if getattr(self.env, "restorable", False) else {},
            "td": td.to_dict(),
            "counters": dict(self.c),
            "running": {"ep_return": self.ep_return, "ep_success": self.ep_success, "win_return": self.win_return,
                        "win_success": self.win_success, "win_episodes": self.win_episodes,
                        "learn_sums": dict(self.learn_sums), "learn_counts": dict(self.learn_counts),
                        "session_returns": self.session_returns},
            "torch_rng": torch.get_rng_state(),
        }

    def _restore(self, collector: Collector) -> None:
        state = checkpoint.load(self.ckpt_path)
        try:
            self.algo.load_state_dict(state["algo"])
            restored_env = bool(state["env"]) and getattr(self.env, "restorable", False)
            if restored_env:  # external environments cannot restore in-flight episodes: they start new ones
                self.env.load_episode_state(state["env"])
                restore_carried_step(collector, state["td"])
            self.c.update(state["counters"])
            run = state["running"]
            self.ep_return.copy_(run["ep_return"])
            self.ep_success.copy_(run["ep_success"])
            self.win_return, self.win_success = run["win_return"], run["win_success"]
            self.win_episodes = run["win_episodes"]
            self.learn_sums = defaultdict(float, run["learn_sums"])
            self.learn_counts = defaultdict(int, run["learn_counts"])
            self.session_returns = [list(r) for r in run.get("session_returns", [])]
            torch.set_rng_state(state["torch_rng"])
        except (KeyError, RuntimeError, TypeError, ValueError) as err:
            raise checkpoint.CheckpointError(
                f"{self.ckpt_path} does not match this run's algorithm and environment ({type(err).__name__}: {err})."
            ) from None
        self.metrics.truncate(self.c["rows"])

    # ------------------------------------------------------------ evaluation
    def _evaluate(self, logger, wall_time: float) -> dict:
        logger.begin_eval(self.c["frames"])
        policy = lambda td: self.algo.act(td, explore=False)  # noqa: E731
        stats = evaluate(policy, self.eval_env, self.exp.info.gamma, self.eval_seed, on_step=logger.eval_step)
        if self.sessions > 1:  # episode b of the evaluation is played by session b // (M / sessions)
            self.session_returns.append(stats.ret.view(self.sessions, -1).mean(1).tolist())
        episodes = float(self.win_episodes)
        self.c["episodes"] += int(episodes)
        row = {
            "frames": self.c["frames"], "episodes": self.c["episodes"], "wall_time_s": wall_time, **stats.means(),
            "train_return": float(self.win_return) / episodes if episodes else math.nan,
            "train_success": float(self.win_success) / episodes if episodes else math.nan,
            **{k: v / self.learn_counts[k] for k, v in self.learn_sums.items()}, **self.algo.diagnostics(),
        }
        self.metrics.append(row)
        logger.log(row, self.c["frames"])
        self.c["rows"] += 1
        self._reset_window()
        return row

    # ------------------------------------------------------------------ loop
    def run(self, resume: bool = False) -> dict:
        self.run_dir.mkdir(parents=True, exist_ok=True)
        budget = self.exp.budget
        collector = make_collector(self.env, lambda td: self.algo.act(td, explore=True))
        if resume:
            self._restore(collector)
        else:
            self.metrics.create()
        logger = make_logger(self.exp.logger, self.run_dir, self.run_name)
        start, offset = time.perf_counter(), self.c["wall_time_s"]
        wall = lambda: offset + time.perf_counter() - start  # noqa: E731
        B = self.algo.num_envs
        bar = tqdm(total=budget.frames, initial=min(self.c["frames"], budget.frames), unit="frame",
                   disable=not budget.progress, desc=f"{self.exp.algo.name} on {self.exp.info.name}",
                   dynamic_ncols=True, mininterval=0.5)
        try:
            if self.c["rows"] == 0:
                self._evaluate(logger, wall())
                self.c["next_eval"] = budget.eval_every
            for batch in collector:
                if self.c["frames"] >= budget.frames:
                    break
                out = batch[:, 0]
                for key, value in self.algo.learn(out).items():
                    self.learn_sums[key] += value
                    self.learn_counts[key] += 1
                self._count_episodes(out)
                self.c["frames"] += B
                bar.update(B)
                last = self.c["frames"] >= budget.frames or 0 < budget.max_seconds <= wall()
                if self.c["frames"] >= self.c["next_eval"] or last:
                    row = self._evaluate(logger, wall())
                    self.c["next_eval"] = (self.c["frames"] // budget.eval_every + 1) * budget.eval_every
                    bar.set_postfix(ret=f"{row['eval_return']:.3f}", success=f"{row['eval_success']:.2f}")
                if self.c["frames"] >= self.c["next_checkpoint"] or last:
                    self.c["wall_time_s"] = wall()
                    checkpoint.save(self.ckpt_path, self._state(carried_step(collector)))
                    self.c["next_checkpoint"] = (
                        self.c["frames"] // budget.checkpoint_every + 1
                    ) * budget.checkpoint_every
                if last:
                    break
        finally:
            collector.shutdown(close_env=False)
            bar.close()
            logger.close()
        return self._finish(wall())

    def _count_episodes(self, out) -> None:
        nxt = out.get("next")
        done = nxt.get("done").view(-1)
        self.ep_return += nxt.get((GROUP, "reward"))[:, 0, 0]
        if "success" in nxt.keys():
            self.ep_success |= nxt.get("success").view(-1)
        self.win_return += (self.ep_return * done).sum()
        self.win_success += (self.ep_success & done).sum()
        self.win_episodes += done.sum()  # added to the total at the next evaluation: no device sync per step
        self.ep_return.masked_fill_(done, 0.0)
        self.ep_success.masked_fill_(done, False)

    def _finish(self, wall_time: float) -> dict:
        rows = self.metrics.read()
        summary = {
            "status": "completed",
            **summarize(rows),
            "frames": self.c["frames"],
            "episodes": self.c["episodes"],
            "evaluations": len(rows),
            "wall_time_s": wall_time,
            "frames_per_s": self.c["frames"] / wall_time if wall_time > 0 else math.nan,
            "seed": self.exp.top.seed,
            "algo": self.exp.algo.name,
            "env": self.exp.info.name,
            "device": str(self.device),
            "versions": versions(),
        }
        if self.session_returns:  # independent sessions: report.py counts each one as a sample
            curves = list(zip(*self.session_returns, strict=True))  # [sessions][evaluations]
            summary["per_session"] = {"sessions": {
                "auc_return": [curve_auc(c) for c in curves], "final_return": [curve_final(c) for c in curves],
                **self.algo.session_metrics()}}
        (self.run_dir / "summary.json").write_text(json.dumps(summary, indent=2))
        plot_curve(rows, self.run_dir / "curve.png", f"{self.exp.algo.name} on {self.exp.info.name}")
        return summary
