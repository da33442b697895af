"""The standard procedure: collect, learn, evaluate, log, checkpoint (docs/ARCHITECTURE.md "One runtime").

Transitions come from a TorchRL ``Collector`` over the batched training environment with the algorithm's exploring
policy: one batch is one joint step of all B episodes, handed to ``algo.learn`` as [B] transitions. Every
``budget.eval_every`` frames the greedy policy is evaluated on M batched episodes and a row is appended to
``metrics.csv``; every ``budget.checkpoint_every`` frames a checkpoint holds the algorithm, the environments' episode
state and RNG, the step the collector carries into its next batch (current observation and recurrent state), the
counters and running sums, so ``resume`` continues exactly where the checkpoint was taken. The environment records
that carried step itself (``BatchedDecPOMDP.carried_step``) and returns it from its next reset after a restore
(``resume_episodes``), which the collector's public ``reset()`` then carries: no private collector state is used.
"""

from __future__ import annotations

import math
from collections import defaultdict

import torch
from torchrl.collectors import Collector

from algorithms.base import Procedure
from dectl.context import Outcome, RunContext
from dectl.plots import Panel
from dectl.schema import ConfigError
from dectl.stats import curve_auc, curve_final
from envs import make_env
from envs.base import GROUP
from envs.evaluation import evaluate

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
        sessions = getattr(exp.algo, "sessions", 1)
        if exp.budget.eval_episodes % sessions:
            raise ConfigError(f"budget.eval_episodes ({exp.budget.eval_episodes}) must be a multiple of algo.sessions "
                              f"({sessions}): each session plays an equal share of the evaluation episodes.")

    def __init__(self, exp, ctx: RunContext):
        super().__init__(exp, ctx)
        self.device = exp.device()
        seed = exp.top.seed
        torch.manual_seed(seed)
        self.algo = exp.algorithm(exp.algo, exp.info, self.device, seed)
        self.env = make_env(exp.env, num_envs=self.algo.num_envs, device=self.device, seed=seed)
        self.eval_seed = seed + EVAL_SEED_OFFSET
        self.eval_env = make_env(exp.env, num_envs=exp.budget.eval_episodes, device=self.device, seed=self.eval_seed)
        self.metrics = ctx.table("metrics.csv", list(BASE_COLUMNS) + list(getattr(self.eval_env, "eval_metric_keys", ()))
                                 + list(self.algo.metric_keys))
        self.sessions = int(getattr(exp.algo, "sessions", 1))
        self.session_returns: list[list[float]] = []  # per evaluation, the greedy return of each session
        B = self.algo.num_envs
        self.c = {"frames": 0, "episodes": 0, "next_eval": 0, "next_checkpoint": exp.budget.checkpoint_every}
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
    def _state(self) -> dict:
        restorable = getattr(self.env, "restorable", False)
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
        if state["env"] and getattr(self.env, "restorable", False):  # external simulators start new episodes
            self.env.resume_episodes(state["env"], state["td"])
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

    # ------------------------------------------------------------ evaluation
    def _evaluate(self) -> dict:
        ctx = self.ctx
        ctx.logger.begin_eval(self.c["frames"])
        policy = lambda td: self.algo.act(td, explore=False)  # noqa: E731
        stats = evaluate(policy, self.eval_env, self.exp.info.gamma, self.eval_seed, on_step=ctx.logger.eval_step)
        if self.sessions > 1:  # episode b of the evaluation is played by session b // (M / sessions)
            self.session_returns.append(stats.ret.view(self.sessions, -1).mean(1).tolist())
        episodes = float(self.win_episodes)
        self.c["episodes"] += int(episodes)
        row = {
            "frames": self.c["frames"], "episodes": self.c["episodes"], "wall_time_s": ctx.wall(), **stats.means(),
            "train_return": float(self.win_return) / episodes if episodes else math.nan,
            "train_success": float(self.win_success) / episodes if episodes else math.nan,
            **{k: v / self.learn_counts[k] for k, v in self.learn_sums.items()}, **self.algo.diagnostics(),
        }
        ctx.write(self.metrics, row, self.c["frames"])
        self._reset_window()
        return row

    # ------------------------------------------------------------------ loop
    def run(self) -> Outcome:
        ctx, budget = self.ctx, self.exp.budget
        collector = make_collector(self.env, ExploringPolicy(self.algo, self.algo.num_envs))
        if ctx.restore(self._load) and getattr(self.env, "restorable", False):
            collector.reset()  # the reset returns the checkpointed carried step (BatchedDecPOMDP.resume_episodes)
        bar = ctx.progress(budget.frames, f"{self.exp.algo.name} on {self.exp.info.name}", self.c["frames"])
        try:
            return self._loop(collector, bar)
        finally:  # an env may hold processes or Ray actors (env=pettingzoo env.num_workers), even after a crash
            self.env.close()
            self.eval_env.close()

    def _loop(self, collector, bar) -> Outcome:
        ctx, budget, B = self.ctx, self.exp.budget, self.algo.num_envs
        try:
            if self.metrics.rows == 0:
                self._evaluate()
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
        self.win_return += (self.ep_return * done).sum()
        self.win_success += (self.ep_success & done).sum()
        self.win_episodes += done.sum()  # added to the total at the next evaluation: no device sync per step
        self.ep_return.masked_fill_(done, 0.0)
        self.ep_success.masked_fill_(done, False)

    def _finish(self) -> Outcome:
        rows = self.metrics.read()
        wall = self.ctx.wall()
        summary = {
            **summarize(rows),
            "frames": self.c["frames"],
            "episodes": self.c["episodes"],
            "evaluations": len(rows),
            "wall_time_s": wall,
            "frames_per_s": self.c["frames"] / wall if wall > 0 else math.nan,
        }
        if self.session_returns:  # independent sessions: report.py counts each one as a sample
            curves = list(zip(*self.session_returns, strict=True))  # [sessions][evaluations]
            summary["per_session"] = {"sessions": {
                "auc_return": [curve_auc(c) for c in curves], "final_return": [curve_final(c) for c in curves],
                **self.algo.session_metrics()}}
        frames = [r["frames"] for r in rows]
        panels = [Panel(label, {"greedy": (frames, [[r[key] for r in rows]])}) for key, label in (
            ("eval_return", "greedy return"), ("eval_discounted_return", "greedy discounted return"),
            ("eval_success", "greedy success"))]
        headline = (f"final return {summary['final_return']:.3f} (discounted {summary['final_discounted_return']:.3f}), "
                    f"success {summary['final_success']:.2f}, AUC return {summary['auc_return']:.3f} | "
                    f"{summary['frames']} frames in {wall:.1f} s ({summary['frames_per_s']:.0f} frames/s)")
        return self.ctx.finish(summary, panels=panels, title=f"{self.exp.algo.name} on {self.exp.info.name}",
                               headline=headline)
