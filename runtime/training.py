"""The standard procedure: collect, learn, evaluate, log, checkpoint (docs/ARCHITECTURE.md "One runtime").

Transitions come from a TorchRL ``Collector`` over the batched training environment with the algorithm's exploring
policy: one batch is one joint step of all B episodes, handed to ``algo.learn`` as [B] transitions. Every
``budget.eval_every`` frames the greedy policy is evaluated on M batched episodes and a row is appended to
``metrics.csv``; every ``budget.checkpoint_every`` frames a checkpoint holds the algorithm, the environments' episode
state and RNG, the step the collector carries into its next batch (current observation and recurrent state), the
counters and running sums, so ``resume`` continues exactly where the checkpoint was taken. The environment records
that carried step itself (``BatchedDecPOMDP.carried_step``) and returns it from its next reset after a restore
(``resume_episodes``), which the collector's public ``reset()`` then carries: no private collector state is used.

A seed-batched job (``seeds`` > 1 or ``algo.vary``; algorithms with ``batches_runs``) trains its K runs in
one loop: one environment of K × B episodes, one evaluation environment of K × M, and per run its own counters,
windows and run directory ``<job>/<label>/`` (``RunContext.child_run``: ``.hydra/config.yaml`` and
``overrides.yaml`` of the equivalent single run, ``metrics.csv``, ``summary.json``), so ``report.py`` reads them as
the runs they stand for. The job's own directory holds the checkpoint (all runs, and every run's rows), a summary
listing the runs and their ``curve.png``.
"""

from __future__ import annotations

import math
from collections import defaultdict

import torch
from torchrl.collectors import Collector

from algorithms.base import Procedure
from dectl.checkpoint import CheckpointError
from dectl.context import Outcome, RunContext
from dectl.outputs import write_text
from dectl.plots import Panel
from dectl.schema import ConfigError
from dectl.stats import curve_auc, curve_final
from envs import ENVS, make_env
from envs.base import GROUP, BatchedDecPOMDP
from envs.capabilities import RestartsEpisodes
from envs.evaluation import eval_metric_keys, evaluate

EVAL_SEED_OFFSET = 1_000_003
BASE_COLUMNS = (
    "frames", "episodes", "wall_time_s", "eval_return", "eval_discounted_return", "eval_success", "eval_length",
    "train_return", "train_success",
)


def summarize(rows: list[dict[str, float]]) -> dict[str, float]:
    """AUC (mean over the curve) and final (mean of the last 10%) of each evaluation metric (docs/SPEC.md §3.6)."""
    out = {}
    extra = [(k, k.removeprefix("eval_")) for k in (rows[0] if rows else {})
             if k.startswith("eval_") and k not in BASE_COLUMNS]  # a domain's own metrics
    for key, name in (("eval_return", "return"), ("eval_discounted_return", "discounted_return"),
                      ("eval_success", "success"), *extra):
        values = [r[key] for r in rows]
        out[f"final_{name}"] = curve_final(values)
        out[f"auc_{name}"] = curve_auc(values)
    return out


CURVES = (("eval_return", "greedy return"), ("eval_discounted_return", "greedy discounted return"),
          ("eval_success", "greedy success"))


class ExploringPolicy:
    """``algo.act(td, explore=True)`` with the output spec a TorchRL collector reads (``spec``, ``out_keys``)."""

    def __init__(self, algo, batch: int):
        self.algo, self.spec = algo, algo.output_spec(batch)
        self.out_keys = list(self.spec.keys(True, True))

    def __call__(self, td):
        return self.algo.act(td, explore=True)


def make_collector(env, policy) -> Collector:
    """A collector that yields one joint step of all of ``env``'s batched episodes per batch ([B, 1])."""
    return Collector(env, policy, frames_per_batch=env.batch_size.numel(), total_frames=-1, track_traj_ids=False,
                     return_same_td=True, trust_policy=True)


class TrainingLoop(Procedure):
    """The procedure of every algorithm that acts and learns (``Algorithm.procedure`` None)."""

    @classmethod
    def check(cls, exp) -> None:
        runs = exp.algorithm.runs_of(exp.algo, exp.top.seed, exp.top.seeds)
        if len(runs) > 1 and not ENVS[exp.env.name].batches_runs:
            arms = " and algo.vary" if getattr(exp.algo, "vary", None) else ""
            raise ConfigError(f"env={exp.info.name} cannot hold several runs' episodes in one batch "
                              f"({len(runs)} runs from seeds={exp.top.seeds}{arms}); run them as "
                              "separate jobs (-m seed=...).")
        tasks = len(getattr(exp.env, "tasks", None) or [])
        if exp.budget.eval_episodes < tasks:
            raise ConfigError(f"budget.eval_episodes ({exp.budget.eval_episodes}) must be at least the number of "
                              f"tasks of env.tasks ({tasks}): each evaluation plays every task.")
        sessions = getattr(exp.algo, "sessions", 1)
        if exp.budget.eval_episodes % sessions:
            raise ConfigError(f"budget.eval_episodes ({exp.budget.eval_episodes}) must be a multiple of algo.sessions "
                              f"({sessions}): each session plays an equal share of the evaluation episodes.")

    def __init__(self, exp, ctx: RunContext):
        super().__init__(exp, ctx)
        self.device = exp.device()
        seed = exp.top.seed
        torch.manual_seed(seed)
        runs = exp.algorithm.runs_of(exp.algo, seed, exp.top.seeds)
        K = self.K = len(runs)
        self.runs = runs
        if K > 1:
            self.algo = exp.algorithm(exp.algo, exp.info, self.device, seed, runs=runs)
        else:
            self.algo = exp.algorithm(runs[0].config, exp.info, self.device, seed)
        seeds = [r.seed for r in runs] if K > 1 else seed
        self.env = make_env(exp.env, num_envs=self.algo.num_envs, device=self.device, seed=seeds)
        # an external simulator (TorchRL's own wrapper) has none of a DecTL domain's declarations: new episodes on
        # resume, no extra columns or files
        self.restorable = isinstance(self.env, BatchedDecPOMDP) and self.env.restorable
        self.eval_seed = [r.seed + EVAL_SEED_OFFSET for r in runs] if K > 1 else seed + EVAL_SEED_OFFSET
        self.eval_env = make_env(exp.env, num_envs=K * exp.budget.eval_episodes, device=self.device,
                                 seed=self.eval_seed)
        columns = list(BASE_COLUMNS) + list(eval_metric_keys(self.eval_env)) + list(self.algo.metric_keys)
        if K > 1:
            if "session_rows" in (ctx.saved_state or {}):
                raise CheckpointError(f"{ctx.checkpoint_path} is a seed-batched job's checkpoint written before its "
                                      "runs' rows were checkpointed with the job's tables; this version cannot "
                                      "resume it (rerun the job).")
            self.children = [self.child(run) for run in runs]
            self.tables = [child.table("metrics.csv", columns) for child in self.children]
        else:
            self.tables = [ctx.table("metrics.csv", columns)]
        self.sessions = int(getattr(exp.algo, "sessions", 1))
        self.session_returns: list[list[float]] = []  # per evaluation, the greedy return of each session
        B = self.algo.num_envs
        self.c = {"frames": 0, "episodes": [0] * K, "next_eval": 0, "next_checkpoint": exp.budget.checkpoint_every}
        self.ep_return = torch.zeros(B, device=self.device)
        self.ep_success = torch.zeros(B, dtype=torch.bool, device=self.device)
        self._reset_window()

    def _reset_window(self):
        K = self.K
        self.win_return = torch.zeros(K, device=self.device)
        self.win_success = torch.zeros(K, device=self.device)
        self.win_episodes = torch.zeros(K, device=self.device)
        self.learn_sums: dict[str, list[float]] = defaultdict(lambda: [0.0] * K)
        self.learn_counts: dict[str, list[int]] = defaultdict(lambda: [0] * K)

    # ------------------------------------------------------------ checkpoints
    def _state(self) -> dict:
        restorable = self.restorable
        return {
            "algo": self.algo.state_dict(),
            "env": self.env.episode_state() if restorable else {},
            "td": self.env.carried_step().to_dict() if restorable else {},
            "counters": dict(self.c),
            "running": {"ep_return": self.ep_return, "ep_success": self.ep_success, "win_return": self.win_return,
                        "win_success": self.win_success, "win_episodes": self.win_episodes,
                        "learn_sums": dict(self.learn_sums), "learn_counts": dict(self.learn_counts),
                        "session_returns": self.session_returns},
            "torch_rng": torch.get_rng_state(),
        }

    def _load(self, state: dict) -> None:
        self.algo.load_state_dict(state["algo"])
        if state["env"] and self.restorable:  # external simulators start new episodes
            self.env.resume_episodes(state["env"], state["td"])
        self.c.update(state["counters"])
        if isinstance(self.c["episodes"], int):
            self.c["episodes"] = [self.c["episodes"]]
        run = state["running"]
        self.ep_return.copy_(run["ep_return"])
        self.ep_success.copy_(run["ep_success"])
        self.win_return, self.win_success = run["win_return"].reshape(-1), run["win_success"].reshape(-1)
        self.win_episodes = run["win_episodes"].reshape(-1)
        listed = lambda v: list(v) if isinstance(v, list) else [v]  # noqa: E731 (one session: an earlier layout)
        self.learn_sums = defaultdict(lambda: [0.0] * self.K, {k: listed(v) for k, v in run["learn_sums"].items()})
        self.learn_counts = defaultdict(lambda: [0] * self.K, {k: listed(v) for k, v in run["learn_counts"].items()})
        self.session_returns = [list(r) for r in run.get("session_returns", [])]
        torch.set_rng_state(state["torch_rng"])

    # ------------------------------------------------------------ evaluation
    def _evaluate(self) -> dict:
        ctx, K = self.ctx, self.K
        ctx.logger.begin_eval(self.c["frames"])
        policy = lambda td: self.algo.act(td, explore=False)  # noqa: E731
        rngs, idle_state = self.algo.run_generators if K > 1 else [], {}

        def on_step(env, t, running):
            # a single run stops evaluating when its episodes have ended: a run's generator must not keep
            # drawing (greedy tie-breaks) for the other runs' longer episodes
            if rngs:
                for k, idle in enumerate((~running.view(K, -1).any(1)).tolist()):
                    if idle and k not in idle_state:
                        idle_state[k] = rngs[k].get_state()
            ctx.logger.eval_step(env, t, running)

        stats = evaluate(policy, self.eval_env, self.exp.info.gamma, self.eval_seed, on_step=on_step)
        for k, state in idle_state.items():
            rngs[k].set_state(state)
        if self.sessions > 1:  # episode b of the evaluation is played by session b // (M / sessions)
            self.session_returns.append(stats.ret.view(self.sessions, -1).mean(1).tolist())
        episodes = self.win_episodes.tolist()
        returns, successes = self.win_return.tolist(), self.win_success.tolist()
        diagnostics = self.algo.diagnostics()
        rows = []
        for k, part in enumerate(stats.split(K) if K > 1 else [stats]):
            self.c["episodes"][k] += int(episodes[k])
            learned = {key: v[k] / self.learn_counts[key][k] for key, v in self.learn_sums.items()
                       if self.learn_counts[key][k]}
            row = {
                "frames": self.c["frames"], "episodes": self.c["episodes"][k], "wall_time_s": ctx.wall(),
                **part.means(),
                "train_return": returns[k] / episodes[k] if episodes[k] else math.nan,
                "train_success": successes[k] / episodes[k] if episodes[k] else math.nan,
                **learned, **{key: v[k] if K > 1 else v for key, v in diagnostics.items()},
            }
            prefix = f"{self.runs[k].label}/" if K > 1 else ""
            ctx.write(self.tables[k], row, self.c["frames"], prefix=prefix)
            rows.append(row)
        self._reset_window()
        return {key: sum(r[key] for r in rows) / K for key in ("eval_return", "eval_success")}

    # ------------------------------------------------------------------ loop
    def run(self) -> Outcome:
        ctx, budget = self.ctx, self.exp.budget
        collector = make_collector(self.env, ExploringPolicy(self.algo, self.algo.num_envs))
        if ctx.restore(self._load):
            if not self.restorable:  # an external simulator: new episodes, seeded by the
                if isinstance(self.env, RestartsEpisodes):  # checkpoint; no partial return carries over
                    self.env.restart_episodes(self.c["frames"])
                self.algo.restart_episodes()
                self.ep_return.zero_()
                self.ep_success.zero_()
            collector.reset()  # restorable: the reset returns the checkpointed carried step (resume_episodes)
        bar = ctx.progress(budget.frames, f"{self.exp.algo.name} on {self.exp.info.name}", self.c["frames"])
        try:
            return self._loop(collector, bar)
        finally:  # an env may hold processes or Ray actors (env=pettingzoo env.num_workers), even after a crash
            self.env.close()
            self.eval_env.close()

    def _loop(self, collector, bar) -> Outcome:
        ctx, budget, B = self.ctx, self.exp.budget, self.algo.num_envs // self.K
        try:
            if self.tables[0].rows == 0:
                self._evaluate()
                self.c["next_eval"] = budget.eval_every
            for batch in collector:
                if self.c["frames"] >= budget.frames:
                    break
                out = batch[:, 0]
                for key, value in self.algo.learn(out).items():
                    sums, counts = self.learn_sums[key], self.learn_counts[key]
                    for k, v in enumerate(value if isinstance(value, list) else [value]):
                        if v is not None:  # None: this run made no update at this step
                            sums[k] += v
                            counts[k] += 1
                self._count_episodes(out)
                self.c["frames"] += B
                bar.update(B)
                last = self.c["frames"] >= budget.frames or 0 < budget.max_seconds <= ctx.wall()
                if self.c["frames"] >= self.c["next_eval"] or last:
                    row = self._evaluate()
                    self.c["next_eval"] = (self.c["frames"] // budget.eval_every + 1) * budget.eval_every
                    bar.set_postfix(ret=f"{row['eval_return']:.3f}", success=f"{row['eval_success']:.2f}")
                if self.c["frames"] >= self.c["next_checkpoint"] or last:
                    ctx.save_checkpoint(self._state())
                    self.c["next_checkpoint"] = (
                        self.c["frames"] // budget.checkpoint_every + 1
                    ) * budget.checkpoint_every
                if last:
                    break
        finally:
            collector.shutdown(close_env=False)
            bar.close()
        return self._finish()

    def _count_episodes(self, out) -> None:
        nxt = out.get("next")
        done = nxt.get("done").view(-1)
        self.ep_return += nxt.get((GROUP, "reward"))[:, 0, 0]
        if "success" in nxt.keys():
            self.ep_success |= nxt.get("success").view(-1)
        K = self.K
        self.win_return += (self.ep_return * done).view(K, -1).sum(1)
        self.win_success += (self.ep_success & done).view(K, -1).sum(1)
        self.win_episodes += done.view(K, -1).sum(1)  # added to the totals at the next evaluation: no sync per step
        self.ep_return.masked_fill_(done, 0.0)
        self.ep_success.masked_fill_(done, False)

    def _summary(self, rows: list[dict[str, float]], k: int, wall: float) -> dict:
        return {
            **summarize(rows),
            "frames": self.c["frames"],
            "episodes": self.c["episodes"][k],
            "evaluations": len(rows),
            "wall_time_s": wall,
            "frames_per_s": self.c["frames"] / wall if wall > 0 else math.nan,
        }

    def _finish(self) -> Outcome:
        for name, obj in self.algo.artifacts(self.exp.env):  # e.g. a specialist's teacher store
            self.ctx.save(name, obj)
        files = self.env.run_files() if isinstance(self.env, BatchedDecPOMDP) else {}
        report = files.pop("report.md", "")
        for name, text in files.items():
            write_text(self.ctx.run_dir / name, text)
        wall = self.ctx.wall()
        if self.K > 1:
            return self._finish_runs(wall, report)
        rows = self.tables[0].read()
        summary = self._summary(rows, 0, wall)
        if self.session_returns:  # independent sessions: report.py counts each one as a sample
            curves = list(zip(*self.session_returns, strict=True))  # [sessions][evaluations]
            summary["per_session"] = {"sessions": {
                "auc_return": [curve_auc(c) for c in curves], "final_return": [curve_final(c) for c in curves],
                **self.algo.session_metrics()}}
        frames = [r["frames"] for r in rows]
        panels = [Panel(label, {"greedy": (frames, [[r[key] for r in rows]])}) for key, label in CURVES]
        headline = (f"final return {summary['final_return']:.3f} (discounted {summary['final_discounted_return']:.3f}), "
                    f"success {summary['final_success']:.2f}, AUC return {summary['auc_return']:.3f} | "
                    f"{summary['frames']} frames in {wall:.1f} s ({summary['frames_per_s']:.0f} frames/s)")
        return self.ctx.finish(summary, report=report, panels=panels,
                               title=f"{self.exp.algo.name} on {self.exp.info.name}", headline=headline)

    def _finish_runs(self, wall: float, report: str = "") -> Outcome:
        """Each run's summary.json in its own directory; the job's lists them, with one curve per arm (the summaries
        keep the key ``sessions`` for the runs, as report.py reads them)."""
        per_arm: dict[str, list[list[dict]]] = defaultdict(list)
        finals = []
        for k, (run, child, table) in enumerate(zip(self.runs, self.children, self.tables, strict=True)):
            rows = table.read()
            summary = child.finish({"algo": self.exp.algo.name, "env": self.exp.info.name, "seed": run.seed,
                                    "device": str(self.device), **self._summary(rows, k, wall),
                                    "batched": {"job": str(self.ctx.run_dir), "sessions": self.K}})
            arm = ",".join(f"{key}={v}" for key, v in run.values.items()) or "seeds"
            per_arm[arm].append(rows)
            finals.append(summary["final_return"])
        frames = [r["frames"] for r in self.tables[0].read()]
        panels = [Panel(label, {arm: (frames, [[r[key] for r in rows] for rows in runs])
                                for arm, runs in per_arm.items()}) for key, label in CURVES]
        total = self.K * self.c["frames"]
        summary = {"frames": self.c["frames"], "sessions": [run.label for run in self.runs], "wall_time_s": wall,
                   "session_frames_per_s": total / wall if wall > 0 else math.nan,
                   "final_return": sum(finals) / len(finals)}
        headline = (f"{self.K} runs × {self.c['frames']} frames in {wall:.1f} s "
                    f"({summary['session_frames_per_s']:.0f} frames/s in all); mean final return "
                    f"{summary['final_return']:.3f}; one run directory per run in {self.ctx.run_dir}")
        return self.ctx.finish(summary, report=report, panels=panels,
                               title=f"{self.exp.algo.name} on {self.exp.info.name}", headline=headline)
