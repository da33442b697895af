"""LeCTR — learning when and what to advise (docs/SPEC.md §3.5): ``algo=lectr``, a procedure of two phases.

1. **Meta-training** (``rounds`` rounds): each round starts ``sessions`` independent sessions at once — every
   task-level learner re-initialised, one batch slot per session (``sessions.py``) — and trains them for
   ``session_frames`` steps with advising by the shared advising policies (``policies.py``), which persist and learn
   across rounds from one meta-transition per step and session: õ_t, ã_t, the team meta-reward r̃_t
   (``meta_rewards.py``; summed over students, minus c per advice exchanged) and õ_{t+1} computed after the
   task-level updates. Per round a row of ``meta_train.csv``, then ``advisers.pt`` (the policies) and a checkpoint
   (resume continues at the next round).
2. **Meta-testing**: the advising policies frozen, ``test_sessions`` fresh teams on held-out seeds train for
   ``test_frames`` steps with LeCTR advising, and the same number with each baseline and control of ``compare``
   (``controls.py``) on the same seeds; the greedy task-level team of every session is evaluated every
   ``eval_every`` frames on ``eval_episodes`` episodes. ``metrics.csv`` holds LeCTR's curve (means over test
   sessions) with the baselines' curves beside it; the run ends with a table of LeCTR vs each baseline (AUC, final
   return, advice exchanged, the share of advice that was optimal; 95% bootstrap CI over test sessions, Welch
   tests) in ``report.md``, ``curve.png`` and ``meta_train.png`` (the per-round
   diagnostics).

With ``randomize`` (default) every session draws a task of the domain's family (``envs/task_family.py``):
meta-training from its training tasks, meta-testing from the held-out ones, so that a memorized answer does not
carry over. The entropy bonus and the meta-exploration ε follow their schedules over the rounds.

``advisers=<run dir>`` loads a previous run's ``advisers.pt`` before meta-training (``rounds=0``: meta-test only).
The budget group is not used except for its ``progress`` flag and ``budget=smoke``, which sets the lengths to
``Lectr.smoke`` (seconds): LeCTR's lengths are its own options. Everything is written through the runtime's
:class:`~dectl.context.RunContext`.
"""

from __future__ import annotations

import csv
import math
import time
from dataclasses import asdict, replace
from pathlib import Path

import numpy as np
import torch

from algorithms.base import Algorithm, Procedure
from algorithms.learners.kinds import RECURRENT_KINDS, check_team_env, team_kinds
from algorithms.teaching.baselines import INDEXED, make_heuristic
from algorithms.teaching.controls import CONTROLS, best_label, constant_play, make_control
from algorithms.teaching.heuristics import NoTeaching
from algorithms.teaching.lectr.config import DEFAULT_COMPARE, LectrConfig
from algorithms.teaching.lectr.knowledge import SPLIT_DOMAINS, resolve
from algorithms.teaching.lectr.policies import AdvisingPolicies, linear, make_policies
from algorithms.teaching.lectr.sessions import SessionBatch
from dectl.context import Outcome
from dectl.outputs import resident_mb
from dectl.plots import Panel, plot_curves
from dectl.schema import ConfigError
from dectl.stats import bootstrap_ci, curve_auc, curve_final, welch_test
from envs import env_config, env_info, make_env
from envs.base import EnvInfo
from envs.capabilities import HasOptimalActions
from envs.task_family import randomized, with_split

TEST_SEED_OFFSET = 500_000
EVAL_KEYS = ("eval_return", "eval_discounted_return", "eval_success", "eval_length")
ADVICE_KEYS = ("advice_requested", "advice_given", "advice_used", "comm_cost")
DETERMINISTIC = ("no_teaching", "fixed_advice")
"""Comparisons that make no random choice: shared sampling leaves them as they are."""


def load_advisers(path: Path, policies: AdvisingPolicies, option: str = "algo.advisers") -> None:
    """Load a run's ``advisers.pt`` (advisers saved before the adapted entropy bonus existed start it at 0)."""
    file = path / "advisers.pt" if path.is_dir() else path
    if not file.is_file():
        raise ConfigError(f"{option}={path} holds no advisers.pt (a LeCTR run directory is expected).")
    try:
        state = torch.load(file, map_location="cpu", weights_only=True)["policies"]
        state.setdefault("entropy_dual", torch.zeros_like(policies.entropy_dual))
        policies.load_state_dict(state)
    except Exception as err:  # noqa: BLE001 - unreadable or unfitting: the same to the user
        raise ConfigError(f"{option}={path}: its advisers.pt is unreadable or its advising policies do not fit "
                          f"this team and environment ({type(err).__name__}).") from None


class LectrProcedure(Procedure):
    """Meta-training rounds, then meta-testing against the baselines (see the module docstring)."""

    def __init__(self, exp, ctx):
        super().__init__(exp, ctx)
        kinds = team_kinds(exp.algo.team, exp.algo.learner.kind, exp.info.n_agents, exp.info.name)
        tabular = kinds[0] not in RECURRENT_KINDS and exp.algo.pretrain_agent is None
        self.cfg = replace(exp.algo, knowledge=resolve(exp.algo.knowledge, exp.info.name, tabular))
        self.info = exp.info
        self.device, self.seed = exp.device(), exp.top.seed
        torch.manual_seed(self.seed)
        self.policies = make_policies(self.cfg, self.info, self.device)
        if self.cfg.advisers:
            load_advisers(Path(self.cfg.advisers), self.policies)
        self.train_env, self.test_env, self.family_note = task_splits(exp.env, self.cfg, self.info)
        self.pretrained = self._pretrain() if self.cfg.pretrain_agent is not None else None
        if self.cfg.knowledge != "none" and not isinstance(make_env(self.test_env, num_envs=1), HasOptimalActions):
            raise ConfigError(f"algo.knowledge={self.cfg.knowledge} pre-trains the informed learners with an optimal "
                              f"adviser, which env={self.info.name} does not know (hallway, room and "
                              "repeated_game do).")
        self.compare, self.fixed_action, self.notes = list(self.cfg.compare), None, []
        if tuple(self.compare) == DEFAULT_COMPARE and not indexed(kinds, self.info):
            self.compare = [m for m in self.compare if m not in INDEXED]
            self.notes.append(f"q_teaching left out of the default comparison: env={self.info.name}'s observations "
                              "have no index for its table.")
        if "fixed_advice" in self.compare:
            try:
                shares = {name: constant_play(cfg, seed=self.seed) for name, cfg in (
                    ("meta-training", self.train_env), ("meta-test", self.test_env))}
            except ConfigError as err:
                self.compare.remove("fixed_advice")
                self.notes.append(f"fixed_advice left out: {err}")
            else:
                self.fixed_action = best_label(shares["meta-training"])
                self.notes.append(constant_play_note(shares))
        self.notes.append(knowledge_note(self.cfg))
        if self.cfg.shared_sampling:
            fixed = [m for m in self.compare if m in DETERMINISTIC]
            if fixed:
                self.notes.append(f"Shared sampling leaves {', '.join(fixed)} unaffected: they make no random choice.")
        self.meta_train = ctx.table("meta_train.csv")
        self.metrics = ctx.table("metrics.csv", ["frames", *EVAL_KEYS, *ADVICE_KEYS, *(
            f"{m}_{k}" for m in self.compare for k in (*EVAL_KEYS, "advice_given"))])
        self.round = 0
        self.meta_train_seconds = 0.0

    def _pretrain(self) -> dict:
        """Transfer: train a team without teaching on the related task; keep the chosen agent's learner."""
        cfg = self.cfg
        related = env_config({**asdict(self.exp.env), **cfg.pretrain_env})
        info = env_info(related)
        if (info.n_agents, info.n_actions) != (self.info.n_agents, self.info.n_actions):
            raise ConfigError("algo.pretrain_env must keep the team and its action spaces (it changes "
                              f"{(self.info.n_agents, self.info.n_actions)} to {(info.n_agents, info.n_actions)}).")
        batch = SessionBatch(cfg, related, info, 1, TEST_SEED_OFFSET * 2 + self.seed, self.device,
                             measure=False)
        for _ in range(cfg.pretrain_frames):
            batch.step(NoTeaching(), learn_advisers=False)
        return batch.team.learners[cfg.pretrain_agent].state_dict()

    def batch(self, sessions: int, seed: int, measure: bool = False) -> SessionBatch:
        """Fresh sessions, each on a task of its phase's split; ``measure``: meta-training (with the meta-reward, on
        the meta-training tasks), else meta-testing (on the held-out tasks)."""
        env = self.train_env if measure else self.test_env
        return SessionBatch(self.cfg, env, self.info, sessions, seed, self.device, self.pretrained, measure)

    # ------------------------------------------------------------------ checkpoints
    def _advisers(self) -> dict:
        return {"policies": self.policies.state_dict(),
                "info": {"n_agents": self.info.n_agents, "obs_dim": self.info.obs_dim}}

    def _state(self) -> dict:
        return {"round": self.round, "policies": self.policies.state_dict(), "optim": self.policies.optim_state(),
                "torch_rng": torch.get_rng_state(), "meta_train_seconds": self.meta_train_seconds}

    def _load(self, state: dict) -> None:
        self.policies.load_state_dict(state["policies"])
        self.policies.load_optim_state(state["optim"])
        self.round = int(state["round"])
        self.meta_train_seconds = float(state["meta_train_seconds"])
        torch.set_rng_state(state["torch_rng"])

    # ------------------------------------------------------------------ the two phases
    def run(self) -> Outcome:
        ctx, cfg = self.ctx, self.cfg
        ctx.restore(self._load)
        total = (cfg.rounds - self.round) * cfg.session_frames + (1 + len(self.compare)) * cfg.test_frames
        bar = ctx.progress(total, f"lectr on {self.info.name}: meta-training", unit="step")
        try:
            while self.round < cfg.rounds:
                start = time.perf_counter()
                row = self._meta_train_round(self.round, bar)
                self.meta_train_seconds += time.perf_counter() - start
                ctx.write(self.meta_train, {**row, "wall_time_s": ctx.wall()}, row["frames"], prefix="meta_train/")
                ctx.save("advisers.pt", self._advisers())
                self.round += 1
                ctx.save_checkpoint(self._state())
                bar.set_postfix(round=self.round, success=f"{row['end_success']:.2f}",
                                advice=f"{row['advice_given']:.0f}")
            if cfg.rounds == 0:
                ctx.save("advisers.pt", self._advisers())
            bar.set_description(f"lectr on {self.info.name}: meta-testing")
            curves = self._meta_test(bar)
        finally:
            bar.close()
        return self._finish(curves)

    def _meta_train_round(self, r: int, bar) -> dict:
        cfg = self.cfg
        batch = self.batch(cfg.sessions, self.seed * 1000 + r, measure=True)
        self.policies.entropy = linear(cfg.entropy, cfg.entropy_end, cfg.entropy_rounds, r)
        self.policies.target_entropy = linear(cfg.target_entropy, 0.0, cfg.entropy_rounds, r)
        batch.meta_epsilon = linear(cfg.meta_epsilon, 0.0, cfg.explore_rounds, r)
        sums: dict[str, float] = {}
        counts: dict[str, int] = {}
        for _ in range(cfg.session_frames):
            for k, v in batch.step(self.policies, learn_advisers=True).items():
                sums[k] = sums.get(k, 0.0) + v
                counts[k] = counts.get(k, 0) + 1
            bar.update(1)
        end = batch.evaluate()
        return {"round": r, "frames": (r + 1) * cfg.session_frames, "rss_mb": resident_mb(),
                "entropy_bonus": self.policies.entropy, "target_entropy": self.policies.target_entropy,
                "meta_epsilon": batch.meta_epsilon,
                **{k: v / counts[k] for k, v in sums.items()}, **batch.diagnostics(),
                "end_success": float(end["eval_success"].mean()), "end_return": float(end["eval_return"].mean()),
                **batch.protocol.metrics()}

    def _meta_test(self, bar) -> dict[str, dict]:
        """Curves [evaluations, test sessions] per method and metric, and the advice accounting."""
        cfg, out = self.cfg, {}
        seed = TEST_SEED_OFFSET + self.seed * 1000
        for method in ("lectr", *self.compare):
            batch = self.batch(cfg.test_sessions, seed)
            if method == "lectr":
                policies = self.policies
            elif method in CONTROLS:
                policies = make_control(method, self.fixed_action, batch.draws)
            else:
                policies = make_heuristic(method, None, self.info, cfg.test_sessions, batch.draws, self.device)
            frames, rows = [0], [batch.evaluate()]
            advice = [batch.protocol.metrics()]
            for t in range(1, cfg.test_frames + 1):
                batch.step(policies, learn_advisers=False)
                bar.update(1)
                if t % cfg.eval_every == 0 or t == cfg.test_frames:
                    frames.append(t)
                    rows.append(batch.evaluate())
                    advice.append(batch.protocol.metrics())
            out[method] = {"frames": frames, **{k: torch.stack([r[k] for r in rows]) for k in rows[0]},
                           "advice": advice, "given": batch.protocol.counts["given"].sum(1),
                           "diagnostics": batch.diagnostics()}
        return out

    def _finish(self, curves: dict) -> Outcome:
        le, cfg = curves["lectr"], self.cfg
        others = [m for m in curves if m != "lectr"]
        for e, frames in enumerate(le["frames"]):
            row = {"frames": frames, **{k: float(le[k][e].mean()) for k in EVAL_KEYS},
                   **{k: le["advice"][e][k] for k in ADVICE_KEYS}}
            for m in others:
                row.update({f"{m}_{k}": float(curves[m][k][e].mean()) for k in EVAL_KEYS})
                row[f"{m}_advice_given"] = curves[m]["advice"][e]["advice_given"]
            self.ctx.write(self.metrics, row, frames, prefix="meta_test/")
        per_session = {}
        for method, c in curves.items():
            ret = c["eval_return"].T.tolist()  # [sessions][evaluations]
            per_session[method] = {"auc_return": [curve_auc(x) for x in ret],
                                   "final_return": [curve_final(x) for x in ret],
                                   "final_success": [curve_final(x) for x in c["eval_success"].T.tolist()],
                                   "advice_given": c["given"].tolist()}
        summary = {"meta_reward": cfg.meta_reward, "knowledge": cfg.knowledge, "shared_sampling": cfg.shared_sampling,
                   "per_session": per_session, "task_family": self.family_note,
                   "fixed_advice_action": self.fixed_action, "notes": self.notes,
                   "advice_diagnostics": {m: c["diagnostics"] for m, c in curves.items()},
                   **{name: float(sum(v) / len(v)) for name, v in per_session["lectr"].items()}}
        for key in ("discounted_return", "success"):
            mean_curve = le[f"eval_{key}"].mean(1).tolist()
            if key != "success":
                summary[f"final_{key}"] = float(curve_final(mean_curve))
            summary[f"auc_{key}"] = float(curve_auc(mean_curve))
        summary["frames"] = le["frames"][-1]
        steps = cfg.rounds * cfg.session_frames  # batched steps (each advances every session once)
        summary["meta_training_steps"] = steps
        seconds = summary["meta_training_seconds"] = self.meta_train_seconds
        headline = "meta-test only (no meta-training rounds)"
        if steps and seconds > 0:
            summary["meta_training_steps_per_s"] = steps / seconds
            summary["meta_training_session_steps_per_s"] = steps * cfg.sessions / seconds
            headline = (f"meta-training: {summary['meta_training_steps_per_s']:.0f} batched steps/s "
                        f"({summary['meta_training_session_steps_per_s']:.0f} session-steps/s)")
        summary["wall_time_s"] = self.ctx.wall()
        panels = [Panel(label, {m: (c["frames"], c[key].T.numpy()) for m, c in curves.items()})
                  for key, label in (("eval_return", "greedy return"), ("eval_success", "greedy success"))]
        report = [f"Tasks: {self.family_note}.", "", *(part for note in self.notes for part in (note, "")),
                  comparison_table(per_session, summary["advice_diagnostics"])]
        if self.round and plot_meta_training(self.ctx.run_dir / "meta_train.png", self.ctx.run_dir / "meta_train.csv"):
            report += ["Meta-training (per round):", "", "![meta-training](meta_train.png)", ""]
        return self.ctx.finish(summary, report="\n".join(report), panels=panels,
                               title=f"LeCTR vs baselines on {self.info.name} (meta-test)",
                               xlabel="frames per session", headline=f"{headline} | run {summary['wall_time_s']:.1f} s")


def comparison_table(per_session: dict, diagnostics: dict | None = None) -> str:
    """Markdown: LeCTR vs each baseline, mean [95% bootstrap CI] over the meta-test sessions, the share of advice
    that was an optimal action, and Welch tests. (Agreement with the teacher's greedy action is in the summary only:
    where every step is advised, the teacher's values exist only for advised actions, so a constant agrees too.)"""
    lines = ["| method | AUC return | final return | advice exchanged | advice optimal |", "|---|---|---|---|---|"]
    for method, v in per_session.items():
        cells = []
        for key in ("auc_return", "final_return", "advice_given"):
            m, lo, hi = bootstrap_ci(v[key])
            cells.append(f"{m:.3f} [{lo:.3f}, {hi:.3f}]" if key != "advice_given" else f"{m:.0f} [{lo:.0f}, {hi:.0f}]")
        d = (diagnostics or {}).get(method, {})
        optimal = d.get("agree_optimal", math.nan)
        cells.append(f"{optimal:.2f}" if math.isfinite(optimal) else "—")
        lines.append(f"| {method} | " + " | ".join(cells) + " |")
    lines += ["", "Welch tests, LeCTR vs each baseline (two-sided; over meta-test sessions):", "",
              "| baseline | AUC diff | p (AUC) | final diff | p (final) |", "|---|---|---|---|---|"]
    for method in (m for m in per_session if m != "lectr"):
        cells = []
        for key in ("auc_return", "final_return"):
            a, b = per_session["lectr"][key], per_session[method][key]
            t, p = welch_test(a, b)
            cells += [f"{sum(a) / len(a) - sum(b) / len(b):+.3f}", f"{p:.3g}" if math.isfinite(p) else "—"]
        lines.append(f"| {method} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def task_splits(env_cfg, cfg: LectrConfig, info: EnvInfo):
    """The env configs of meta-training and meta-testing (the family's train and held-out tasks) and a line saying
    what the sessions' tasks are."""
    family_cfg = randomized(env_cfg, info.n_actions) if cfg.randomize else env_cfg
    family = getattr(family_cfg, "family", None)
    if family is None or not family.active:
        return env_cfg, env_cfg, "one fixed task (meta-test sessions differ from meta-training only in their seeds)"
    if cfg.pretrain_agent is not None:
        raise ConfigError("algo.pretrain_agent pre-trains on one fixed task: set algo.randomize=false (and no "
                          "env.family) for the transfer scenario.")
    parts = [name for name, on in (("permuted action labels", family.permute_actions), ("mirrored layouts",
             family.mirror), (f"sizes {family.sizes} (held out: {family.test_sizes})", family.sizes)) if on]
    train, test = with_split(family_cfg, "train"), with_split(family_cfg, "test")
    tasks = make_env(train, num_envs=1).family
    if tasks.held_out_tasks == 0:
        where = ("meta-test on the same tasks: nothing is held out (no permuted labels, or ⌊held_out · A!⌋ = 0, and "
                 "no env.family.test_sizes)")
    else:
        held = [f"{tasks.held_permutations} of {len(tasks.perms)} permutations"] * bool(tasks.held_permutations) + [
            f"sizes {family.test_sizes}"] * bool(family.test_sizes)
        where = (f"meta-test on {tasks.held_out_tasks} held-out tasks ({' and '.join(held)}), meta-training on "
                 f"{len(tasks.tasks)}")
    return train, test, f"a task per session: {', '.join(parts)}; {where}"


def indexed(kinds: list[str], info: EnvInfo) -> bool:
    """The heuristics that keep statistics per observation index (``INDEXED``) can run with this team."""
    try:
        check_team_env(kinds, info, "", needs_index=True)
    except ConfigError:
        return False
    return True


def knowledge_note(cfg: LectrConfig) -> str:
    """A line: what the agents know at a session's start and how the advisers draw their random choices."""
    know = {"none": "every agent starts fresh",
            "informed_peer": f"one agent per session (the role drawn per session) starts knowing a share "
                             f"{cfg.informed_level:g} of what {cfg.informed_frames} optimal steps on the session's own "
                             "task taught it, the others fresh",
            "split_knowledge": f"the cells are dealt out among the agents per session; each starts knowing a share "
                               f"{cfg.informed_level:g} of its part (from {cfg.informed_frames} optimal steps on the "
                               "session's own task)"}[cfg.knowledge]
    draws = ("shared sampling: one uniform per session and step for the students, one for the teachers (LeCTR, "
             "controls and heuristics alike)" if cfg.shared_sampling else "independent draws per adviser")
    return f"Knowledge ({cfg.knowledge}): {know}. Random choices: {draws}."


def constant_play_note(shares: dict[str, list[float]]) -> str:
    """A line: how often the team's constant play of each label succeeds on the meta-training and meta-test tasks."""
    cells = "; ".join(f"{name} tasks " + ", ".join(f"{k}: {v:.2f}" for k, v in enumerate(values))
                      for name, values in shares.items())
    return f"Success of the whole team always playing one label (the fixed_advice control's choice): {cells}."


def plot_meta_training(path: Path, table: Path) -> bool:
    """Request and advice rates, advice agreement and actor entropy over the meta-training rounds."""
    with open(table, newline="") as f:
        rows = list(csv.DictReader(f))
    if not rows:
        return False
    x = [float(r["round"]) for r in rows]
    col = lambda k: np.array([[float(r.get(k) or "nan") for r in rows]])  # noqa: E731
    panels = [Panel("rate per student and step", {k: (x, col(k)) for k in ("request_rate", "advice_rate")}),
              Panel("share of advice", {k: (x, col(k)) for k in ("agree_optimal", "agree_teacher_greedy",
                                                                 "agree_student_greedy")}),
              Panel("actor entropy", {k: (x, col(k)) for k in ("student_entropy", "teacher_entropy")}),
              Panel("greedy success at round end", {"end_success": (x, col("end_success"))})]
    plot_curves(path, panels, "LeCTR meta-training", "round")
    return True


class Lectr(Algorithm):
    """``algo=lectr``: the schema, capability flags and checks; :class:`LectrProcedure` runs it."""

    name = "lectr"
    Config = LectrConfig
    min_agents = 2
    procedure = LectrProcedure
    smoke = {"sessions": 4, "rounds": 1, "session_frames": 60, "test_sessions": 2, "test_frames": 60,
             "eval_every": 20, "eval_episodes": 2, "informed_frames": 30}

    @classmethod
    def check_config(cls, cfg: LectrConfig, info: EnvInfo) -> None:
        if cfg.pretrain_agent is not None and cfg.pretrain_agent >= info.n_agents:
            raise ConfigError(f"algo.pretrain_agent ({cfg.pretrain_agent}) is not an agent of env={info.name} "
                              f"(0..{info.n_agents - 1}).")
        kinds = team_kinds(cfg.team, cfg.learner.kind, info.n_agents, info.name)
        if cfg.knowledge not in ("none", "auto") and info.obs_cardinality is None:
            raise ConfigError(f"algo.knowledge={cfg.knowledge} starts agents from pre-trained tables, which need "
                              f"discrete observations; env={info.name}'s are continuous (there, LeCTR runs with "
                              "algo.learner.kind=drqn and algo.knowledge=none).")
        check_team_env(kinds, info, "lectr")
        for name in cfg.compare:
            if name in INDEXED and not (tuple(cfg.compare) == DEFAULT_COMPARE and not indexed(kinds, info)):
                check_team_env(kinds, info, f"{name} (in algo.compare)", needs_index=True)
        if cfg.pretrain_agent is not None and kinds[0] in RECURRENT_KINDS:
            raise ConfigError("algo.pretrain_agent transplants a tabular learner's tables; recurrent learners "
                              f"({kinds[0]}) cannot start pre-trained.")
        if cfg.knowledge not in ("none", "auto"):
            if kinds[0] in RECURRENT_KINDS:
                raise ConfigError(f"algo.knowledge={cfg.knowledge} starts agents from pre-trained tables, which "
                                  f"recurrent learners ({kinds[0]}) do not have; use a tabular learner.kind (q, "
                                  "hysteretic_q, actor_critic) on a domain with discrete observations.")
            if cfg.pretrain_agent is not None:
                raise ConfigError(f"algo.knowledge={cfg.knowledge} and algo.pretrain_agent both decide what an agent "
                                  "knows at the start; set one of them.")
            if cfg.knowledge == "split_knowledge" and info.name not in SPLIT_DOMAINS:
                raise ConfigError(f"algo.knowledge=split_knowledge needs agents that share one task and observation "
                                  f"space, which env={info.name} does not have; the domains that can split: "
                                  f"{', '.join(SPLIT_DOMAINS)}.")
        for key in ("session_frames", "test_frames"):
            if getattr(cfg, key) < info.horizon:
                raise ConfigError(f"algo.{key} ({getattr(cfg, key)}) is shorter than one episode of "
                                  f"env={info.name} (horizon {info.horizon}).")
