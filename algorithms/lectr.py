"""LeCTR — learning when and what to advise (SPEC.md §3.5): ``algo=lectr``.

A run has two phases, written into the run directory:

1. **Meta-training** (``rounds`` rounds): each round starts ``sessions`` independent sessions at once — every
   task-level learner re-initialised, one batch slot per session — and trains them for ``session_frames`` steps with
   advising by the shared advising policies (``algorithms/lectr_policies.py``), which persist and learn across rounds
   from one meta-transition per step and session: õ_t, ã_t, the team meta-reward r̃_t (summed over students, minus c
   per advice exchanged) and õ_{t+1} computed after the task-level updates. Per round a row of ``meta_train.csv``;
   after each round ``advisers.pt`` (the policies) and a checkpoint (resume continues at the next round).
2. **Meta-testing**: the advising policies frozen, ``test_sessions`` fresh teams on held-out seeds train for
   ``test_frames`` steps with LeCTR advising, and the same number without teaching on the same seeds; the greedy
   task-level team of every session is evaluated every ``eval_every`` frames on ``eval_episodes`` episodes.
   ``metrics.csv`` holds LeCTR's curve (means over test sessions) with the no-teaching curve beside it, and the run
   ends by printing LeCTR vs no teaching (AUC, final return, advice exchanged; 95% bootstrap CI over test sessions,
   Welch test) and writing ``curve.png``.

Meta-rewards (``meta_reward``), computed from the student's learner before and after its update on the step's
(possibly advised) experience: ``veg`` 1[V̂_S after − V̂_S before > τ] with V̂_S(o) = max_a Q_S(o, a) at the
student's observation; ``jvg`` the change in the team's greedy discounted return over the step, estimated by
``jvg_episodes`` greedy rollouts per session from initial states; ``qtr`` I_T(o_S, â) of every executed advice;
``tdg`` |δ| before − |δ| after the update on that transition. Then c is subtracted per advice exchanged.

``advisors=<run dir>`` loads a previous run's ``advisers.pt`` before meta-training (``rounds=0``: meta-test only).
The budget group is not used except for its ``progress`` flag: LeCTR's lengths are its own options.
"""

from __future__ import annotations

import json
import math
import os
import time
from dataclasses import dataclass
from pathlib import Path

import torch
from tqdm.auto import tqdm

from algorithms.advising import Adviser, AdvisingProtocol, importance
from algorithms.base import Algorithm
from algorithms.learners import LearnerConfig, check_team, make_learner, team_kinds
from algorithms.lectr_policies import AdvisingPolicies
from dectl import checkpoint
from dectl.evaluation import evaluate
from dectl.loggers import make_logger
from dectl.schema import ConfigError, check_ranges, param
from dectl.stats import bootstrap_ci, curve_auc, curve_final, welch_test
from envs import make_env
from envs.base import GROUP, EnvInfo

META_REWARDS = ("veg", "jvg", "qtr", "tdg")
TEST_SEED_OFFSET = 500_000


@dataclass
class LectrConfig:
    """LeCTR: advising policies learned across sessions of task-level learning (SPEC.md §3.5)."""

    name: str = param("lectr", "algorithm name")
    learner: LearnerConfig = param(help="the task-level learners' hyperparameters", factory=LearnerConfig)
    team: list[str] = param(help="per-agent learner kinds; [] = learner.kind for every agent", factory=list)
    meta_reward: str = param("veg", "meta-reward: veg, jvg, qtr or tdg", choices=META_REWARDS)
    veg_threshold: float = param(0.0, "τ of VEG: a value gain above it counts", ge=0.0)
    jvg_episodes: int = param(1, "greedy rollouts per session and step for JVG", ge=1)
    cost: float = param(0.0, "communication cost c subtracted from the meta-reward per advice", ge=0.0)
    budget: int | None = param(None, "advice each agent may give per session (null = unlimited)", ge=0)
    priority: list[int] | None = param(None, "fixed order in which teammates answer a student (null: i+1, i+2, …)")
    sessions: int = param(32, "meta-training sessions run at once (one batch slot each)", ge=1)
    rounds: int = param(8, "meta-training rounds; each re-initialises every task-level learner", ge=0)
    session_frames: int = param(3000, "steps of one meta-training session", ge=1)
    update_every: int = param(4, "steps between advising-policy updates (each on the meta-transitions since)", ge=1)
    test_sessions: int = param(10, "meta-test sessions (held-out seeds), for LeCTR and for no teaching", ge=2)
    test_frames: int = param(3000, "steps of one meta-test session", ge=1)
    eval_every: int = param(250, "meta-test frames between greedy evaluations", ge=1)
    eval_episodes: int = param(10, "greedy evaluation episodes per test session", ge=1)
    hidden: int = param(64, "hidden units of the advising networks", ge=1)
    actor_lr: float = param(3e-4, "learning rate of the advising actors", gt=0.0)
    critic_lr: float = param(1e-3, "learning rate of the centralized critic", gt=0.0)
    meta_gamma: float = param(0.9, "discount γ̃ of the advising level", ge=0.0, lt=1.0)
    entropy: float = param(0.01, "entropy bonus of the advising actors", ge=0.0)
    target_tau: float = param(0.01, "Polyak rate of the critic's target copy", gt=0.0, le=1.0)
    advisors: str | None = param(None, "a LeCTR run directory whose advisers.pt initialises the advising policies")
    pretrain_agent: int | None = param(None, "transfer: this agent's learner starts every session pre-trained", ge=0)
    pretrain_env: dict = param(help="transfer: env options of the related task it is pre-trained on (e.g. length)",
                               factory=dict)
    pretrain_frames: int = param(3000, "transfer: steps of pre-training (a team without teaching)", ge=1)
    compare: list[str] = param(help="teaching baselines meta-tested on the same seeds, learners and budget",
                               factory=lambda: ["no_teaching"])

    def check(self, prefix: str) -> None:
        check_ranges(self.learner, f"{prefix}.learner")
        check_team(self.team, prefix)
        from algorithms.teaching import HEURISTICS

        unknown = [k for k in self.compare if k not in HEURISTICS]
        if unknown:
            raise ConfigError(f"{prefix}.compare has unknown baselines {unknown} (known: {', '.join(HEURISTICS)}).")
        if "no_teaching" not in self.compare:
            raise ConfigError(f"{prefix}.compare must include no_teaching (the reference of every comparison).")


class MetaActions(Adviser):
    """Carries out meta-actions sampled beforehand: request[B, n], advice[B, P] (A = no advice)."""

    def __init__(self, request, advice, pairs, none: int):
        self.request_, self.advice_, self.none = request, advice, none
        self.pair_index = {pair: p for p, pair in enumerate(pairs)}

    def request(self, view):
        return self.request_[:, view.student] == 1

    def advise(self, view):
        a = self.advice_[:, self.pair_index[(view.student.student, view.teacher)]]
        return a != self.none, a.clamp(max=self.none - 1)


class SessionBatch:
    """B independent sessions: one environment slot, a team of fresh learners and advising accounting each."""

    def __init__(self, cfg: LectrConfig, env_cfg, info: EnvInfo, sessions: int, seed: int, device,
                 pretrained: dict | None = None):
        self.cfg, self.info, self.B, self.device = cfg, info, sessions, device
        self.rng = torch.Generator(device=device)
        self.rng.manual_seed(seed)
        kinds = team_kinds(cfg.team, cfg.learner.kind, info.n_agents, info.name)
        self.learners = [make_learner(k, cfg.learner, info.obs_cardinality, info.n_actions[i], info.gamma, sessions,
                                      device, self.rng) for i, k in enumerate(kinds)]
        if pretrained is not None:
            self.learners[cfg.pretrain_agent].transplant(pretrained)
        self.protocol = AdvisingProtocol(self.learners, sessions, cfg.budget, cfg.cost, cfg.priority, True, None,
                                         device)
        self.env = make_env(env_cfg, num_envs=sessions, device=device, seed=seed)
        self.eval_env = make_env(env_cfg, num_envs=sessions * cfg.eval_episodes, device=device, seed=seed + 1)
        self.jvg_env = (make_env(env_cfg, num_envs=sessions * cfg.jvg_episodes, device=device, seed=seed + 2)
                        if cfg.meta_reward == "jvg" else None)
        self.seed = seed
        self.pending: list[tuple[torch.Tensor, ...]] = []  # meta-transitions since the last adviser update
        self.td = self.env.reset()
        self.j_before = self.greedy_return(self.jvg_env, seed + 2) if self.jvg_env is not None else None

    # ------------------------------------------------------------------ values
    def values(self, obs_index: torch.Tensor, pairs) -> tuple[torch.Tensor, torch.Tensor]:
        """Own values [B, n, A] and each pair's teacher values at the student's observation [B, P, A] (zero-padded,
        the teacher's restricted to the actions both have)."""
        B, A = obs_index.shape[0], self.info.max_actions
        own = torch.zeros(B, self.info.n_agents, A, device=self.device)
        for i, lrn in enumerate(self.learners):
            own[:, i, : lrn.n_actions] = lrn.q_values(obs_index[:, i])
        teacher = torch.zeros(B, len(pairs), A, device=self.device)
        for p, (i, j) in enumerate(pairs):
            common = min(self.learners[i].n_actions, self.learners[j].n_actions)
            teacher[:, p, :common] = self.learners[j].q_values(obs_index[:, i])[:, :common]
        return own, teacher

    def greedy_policy(self, td):
        obs = td.get((GROUP, "observation_index"))
        td.set((GROUP, "action"), torch.stack([lrn.act(obs[:, i], False) for i, lrn in enumerate(self.learners)], 1))
        return td

    def greedy_return(self, env, seed) -> torch.Tensor:
        """Mean greedy discounted return of each session's team [B]."""
        stats = evaluate(self.greedy_policy, env, self.info.gamma, seed)
        return stats.discounted_return.view(self.B, -1).mean(1)

    def evaluate(self) -> dict[str, torch.Tensor]:
        """Greedy return, discounted return, success and length per session, [B] each."""
        s = evaluate(self.greedy_policy, self.eval_env, self.info.gamma, self.seed + 1)
        per = lambda x: x.float().view(self.B, -1).mean(1)  # noqa: E731
        return {"eval_return": per(s.ret), "eval_discounted_return": per(s.discounted_return),
                "eval_success": per(s.success), "eval_length": per(s.length)}

    # ------------------------------------------------------------------ one step
    def step(self, policies: AdvisingPolicies | Adviser, learn_advisers: bool) -> dict[str, float]:
        """Act (advised by LeCTR's ``policies`` or a heuristic adviser), step, update the learners; with
        ``learn_advisers``, also train the advising policies."""
        td, cfg = self.td, self.cfg
        obs = td.get((GROUP, "observation_index"))
        intended = torch.stack([lrn.act(obs[:, i], True) for i, lrn in enumerate(self.learners)], 1)
        if isinstance(policies, AdvisingPolicies):
            own, teach = self.values(obs, policies.pairs)
            s_obs, p_obs = policies.meta_obs(td.get((GROUP, "observation")), own, teach)
            request, advice = policies.sample(s_obs, p_obs, self.rng)
            adviser = MetaActions(request, advice, policies.pairs, policies.A)
        else:
            adviser = policies
        step = self.protocol.step(adviser, obs, intended)
        td.set((GROUP, "action"), step.action)
        out, self.td = self.env.step_and_maybe_reset(td)
        if not learn_advisers:
            self._update_learners(self._transitions(out, step.action))
            return {}
        reward = self._meta_reward(out, step, obs, intended)
        n_advice = step.advised.float().sum(1)
        reward = reward - cfg.cost * n_advice
        nxt = out.get("next")
        next_obs = nxt.get((GROUP, "observation_index"))
        own2, teach2 = self.values(next_obs, policies.pairs)
        s_next, p_next = policies.meta_obs(nxt.get((GROUP, "observation")), own2, teach2)
        self.pending.append((s_obs, p_obs, request, advice, reward, s_next, p_next))
        logs = {"meta_reward": float(reward.mean())}
        if len(self.pending) >= cfg.update_every:
            batch = [torch.cat(parts) for parts in zip(*self.pending, strict=True)]
            self.pending.clear()
            logs.update(policies.update(*batch, generator=self.rng))
        return logs

    def _transitions(self, out, action) -> list[tuple[torch.Tensor, ...]]:
        """Each agent's (obs, action, reward, next_obs, terminated) of this step, [B] each."""
        obs, nxt = out.get((GROUP, "observation_index")), out.get("next")
        next_obs = nxt.get((GROUP, "observation_index"))
        reward, terminated = nxt.get((GROUP, "reward"))[..., 0], nxt.get((GROUP, "terminated"))[..., 0]
        return [(obs[:, i], action[:, i], reward[:, i], next_obs[:, i], terminated[:, i])
                for i in range(self.info.n_agents)]

    def _update_learners(self, transitions) -> None:
        for lrn, t in zip(self.learners, transitions, strict=True):
            lrn.update(*t)

    def _meta_reward(self, out, step, obs, intended) -> torch.Tensor:
        """The team meta-reward [B] of this step (before the cost); updates the task-level learners."""
        kind, n, learners = self.cfg.meta_reward, self.info.n_agents, self.learners
        transitions = self._transitions(out, step.action)
        if kind == "qtr":  # with the teachers' values before the update
            reward = torch.zeros(self.B, device=self.device)
            for i in range(n):
                for j in range(n):
                    if i != j:
                        common = min(learners[i].n_actions, learners[j].n_actions)
                        q_t = learners[j].q_values(obs[:, i])[:, :common]
                        reward += qtr_reward(q_t, intended[:, i], step.teacher[:, i] == j)
        if kind == "veg":
            before_v = [lrn.q_values(obs[:, i]).max(-1).values for i, lrn in enumerate(learners)]
        if kind == "tdg":
            before_td = [lrn.td_error(*t).abs() for lrn, t in zip(learners, transitions, strict=True)]
        self._update_learners(transitions)
        if kind == "veg":
            return sum(veg_reward(before_v[i], lrn.q_values(obs[:, i]).max(-1).values, self.cfg.veg_threshold)
                       for i, lrn in enumerate(learners))
        if kind == "tdg":
            return sum(tdg_reward(b, lrn.td_error(*t).abs())
                       for lrn, t, b in zip(learners, transitions, before_td, strict=True))
        if kind == "jvg":
            after = self.greedy_return(self.jvg_env, self.seed + 2)
            gain, self.j_before = after - self.j_before, after
            return gain
        return reward


def resident_mb() -> float:
    """Resident memory of this process (MB; NaN where /proc is absent): meta_train.csv shows it stays flat."""
    try:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20
    except (OSError, ValueError):
        return math.nan


def veg_reward(value_before: torch.Tensor, value_after: torch.Tensor, threshold: float) -> torch.Tensor:
    """VEG: 1[V̂_S after − V̂_S before > τ]."""
    return (value_after - value_before > threshold).float()


def tdg_reward(td_before: torch.Tensor, td_after: torch.Tensor) -> torch.Tensor:
    """TDG: the reduction of the student's |TD error| on the experience."""
    return td_before - td_after


def qtr_reward(q_teacher: torch.Tensor, intended: torch.Tensor, advised: torch.Tensor) -> torch.Tensor:
    """QTR: I_T(o_S, â) where the teacher advised (â the student's intended action; the worst action if the
    teacher lacks it), 0 elsewhere."""
    common = q_teacher.shape[-1]
    imp = torch.where(intended < common, importance(q_teacher, intended.clamp(max=common - 1)),
                      importance(q_teacher))
    return imp * advised


class Lectr(Algorithm):
    """Registered as ``algo=lectr``; runs its own two-phase loop (``run``) instead of the standard trainer."""

    name = "lectr"
    Config = LectrConfig
    needs_discrete_observations = True

    @classmethod
    def check_env(cls, info: EnvInfo) -> None:
        super().check_env(info)
        if info.n_agents < 2:
            raise ConfigError(f"algo=lectr needs a team of at least two agents (env={info.name} has one).")

    @classmethod
    def check_config(cls, cfg: LectrConfig, info: EnvInfo) -> None:
        if cfg.pretrain_agent is not None and cfg.pretrain_agent >= info.n_agents:
            raise ConfigError(f"algo.pretrain_agent ({cfg.pretrain_agent}) is not an agent of env={info.name} "
                              f"(0..{info.n_agents - 1}).")
        team_kinds(cfg.team, cfg.learner.kind, info.n_agents, info.name)
        for key in ("session_frames", "test_frames"):
            if getattr(cfg, key) < info.horizon:
                raise ConfigError(f"algo.{key} ({getattr(cfg, key)}) is shorter than one episode of "
                                  f"env={info.name} (horizon {info.horizon}).")

    @property
    def num_envs(self) -> int:
        return int(self.config.sessions)


def make_policies(cfg: LectrConfig, info: EnvInfo, device) -> AdvisingPolicies:
    return AdvisingPolicies(info.n_agents, info.obs_dim, info.n_actions, cfg.hidden, cfg.actor_lr, cfg.critic_lr,
                            cfg.meta_gamma, cfg.entropy, cfg.target_tau).to(device)


def load_advisers(path: Path, policies: AdvisingPolicies) -> None:
    file = path / "advisers.pt" if path.is_dir() else path
    if not file.is_file():
        raise ConfigError(f"algo.advisors={path} holds no advisers.pt (a LeCTR run directory is expected).")
    state = torch.load(file, map_location="cpu", weights_only=True)
    try:
        policies.load_state_dict(state["policies"])
    except (KeyError, RuntimeError) as err:
        raise ConfigError(f"algo.advisors={path}: its advising policies do not fit this team and environment "
                          f"({type(err).__name__}).") from None


class LectrRun:
    """The two phases of one ``algo=lectr`` run (see the module docstring)."""

    def __init__(self, exp, run_dir: Path, run_name: str = "run"):
        self.exp, self.cfg, self.info, self.run_name = exp, exp.algo, exp.info, run_name
        self.run_dir, self.device, self.seed = Path(run_dir), exp.device(), exp.top.seed
        torch.manual_seed(self.seed)
        self.policies = make_policies(self.cfg, self.info, self.device)
        if self.cfg.advisors:
            load_advisers(Path(self.cfg.advisors), self.policies)
        self.ckpt_path = self.run_dir / "checkpoints" / "last.pt"
        self.pretrained = self._pretrain() if self.cfg.pretrain_agent is not None else None

    def _pretrain(self) -> dict:
        """Transfer: train a team without teaching on the related task; keep the chosen agent's learner."""
        from dataclasses import asdict

        from algorithms.heuristics import NoTeaching
        from envs import env_config, env_info

        cfg = self.cfg
        related = env_config({**asdict(self.exp.env), **cfg.pretrain_env})
        info = env_info(related)
        if (info.n_agents, info.n_actions) != (self.info.n_agents, self.info.n_actions):
            raise ConfigError("algo.pretrain_env must keep the team and its action spaces (it changes "
                              f"{(self.info.n_agents, self.info.n_actions)} to {(info.n_agents, info.n_actions)}).")
        batch = SessionBatch(cfg, related, info, 1, TEST_SEED_OFFSET * 2 + self.seed, self.device)

        for _ in range(cfg.pretrain_frames):
            batch.step(NoTeaching(), learn_advisers=False)
        return batch.learners[cfg.pretrain_agent].state_dict()

    def _batch(self, sessions: int, seed: int) -> SessionBatch:
        return SessionBatch(self.cfg, self.exp.env, self.info, sessions, seed, self.device, self.pretrained)

    def _save_advisers(self) -> None:
        tmp = self.run_dir / "advisers.pt.tmp"
        torch.save({"policies": self.policies.state_dict(), "info": {"n_agents": self.info.n_agents,
                                                                     "obs_dim": self.info.obs_dim}}, tmp)
        tmp.replace(self.run_dir / "advisers.pt")

    def run(self, resume: bool = False) -> dict:
        self.run_dir.mkdir(parents=True, exist_ok=True)
        cfg, start = self.cfg, time.perf_counter()
        first_round, offset = 0, 0.0
        if resume and self.ckpt_path.is_file():
            state = checkpoint.load(self.ckpt_path)
            self.policies.load_state_dict(state["policies"])
            self.policies.load_optim_state(state["optim"])
            first_round, offset = int(state["round"]), float(state["wall_time_s"])
            torch.set_rng_state(state["torch_rng"])
        elif not resume:
            (self.run_dir / "meta_train.csv").write_text("")
        total = (cfg.rounds - first_round) * cfg.session_frames + (1 + len(cfg.compare)) * cfg.test_frames
        bar = tqdm(total=total, unit="step", disable=not self.exp.budget.progress, dynamic_ncols=True,
                   mininterval=0.5, desc=f"lectr on {self.info.name}: meta-training")
        wall = lambda: offset + time.perf_counter() - start  # noqa: E731
        self.logger = make_logger(self.exp.logger, self.run_dir, self.run_name)
        try:
            for r in range(first_round, cfg.rounds):
                row = self._meta_train_round(r, bar)
                row["wall_time_s"] = wall()
                self._append_csv(self.run_dir / "meta_train.csv", row)
                self.logger.log({f"meta_train/{k}": v for k, v in row.items()}, row["frames"])
                self._save_advisers()
                checkpoint.save(self.ckpt_path, {
                    "round": r + 1, "wall_time_s": wall(), "policies": self.policies.state_dict(),
                    "optim": self.policies.optim_state(), "torch_rng": torch.get_rng_state()})
                bar.set_postfix(round=r + 1, success=f"{row['end_success']:.2f}", advice=f"{row['advice_given']:.0f}")
            self.meta_train_seconds = time.perf_counter() - start
            if cfg.rounds == 0:
                self._save_advisers()
            bar.set_description(f"lectr on {self.info.name}: meta-testing")
            curves = self._meta_test(bar)
            summary = self._finish(curves, wall())
        finally:
            bar.close()
            self.logger.close()
        return summary

    def _meta_train_round(self, r: int, bar) -> dict:
        cfg = self.cfg
        batch = self._batch(cfg.sessions, self.seed * 1000 + r)
        sums: dict[str, float] = {}
        counts: dict[str, int] = {}
        for _ in range(cfg.session_frames):
            for k, v in batch.step(self.policies, learn_advisers=True).items():
                sums[k] = sums.get(k, 0.0) + v
                counts[k] = counts.get(k, 0) + 1
            bar.update(1)
        end = batch.evaluate()
        metrics = batch.protocol.metrics()
        return {"round": r, "frames": (r + 1) * cfg.session_frames, "rss_mb": resident_mb(),
                **{k: v / counts[k] for k, v in sums.items()},
                "end_success": float(end["eval_success"].mean()), "end_return": float(end["eval_return"].mean()),
                **metrics}

    def _meta_test(self, bar) -> dict[str, dict]:
        """Curves [evaluations, test sessions] per method and metric, and the advice accounting."""
        cfg, out = self.cfg, {}
        seed = TEST_SEED_OFFSET + self.seed * 1000
        from algorithms.teaching import make_heuristic

        for method in ("lectr", *cfg.compare):
            batch = self._batch(cfg.test_sessions, seed)
            policies = self.policies if method == "lectr" else make_heuristic(
                method, None, self.info, cfg.test_sessions, batch.rng, self.device)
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
                           "advice": advice, "given": batch.protocol.counts["given"].sum(1)}
        return out

    def _finish(self, curves: dict, wall_time: float) -> dict:
        le = curves["lectr"]
        keys = ("eval_return", "eval_discounted_return", "eval_success", "eval_length")
        advice_keys = ("advice_requested", "advice_given", "advice_used", "comm_cost")
        others = [m for m in curves if m != "lectr"]
        from dectl.train import MetricsFile  # late: dectl.train imports the registry

        cols = ["frames", *keys, *advice_keys, *(f"{m}_{k}" for m in others for k in (*keys, "advice_given"))]
        metrics = MetricsFile(self.run_dir / "metrics.csv", cols)
        metrics.create()
        for e, frames in enumerate(le["frames"]):
            vals = [float(le[k][e].mean()) for k in keys] + [le["advice"][e][k] for k in advice_keys] + [
                float(curves[m][k][e].mean()) if k != "advice_given" else curves[m]["advice"][e][k]
                for m in others for k in (*keys, "advice_given")]
            row = dict(zip(cols[1:], vals, strict=True))
            metrics.append({"frames": frames, **row})
            self.logger.log({f"meta_test/{k}": v for k, v in row.items()}, frames)
        per_session = {}
        for method, c in curves.items():
            ret = c["eval_return"].T.tolist()  # [sessions][evaluations]
            per_session[method] = {"auc_return": [curve_auc(x) for x in ret],
                                   "final_return": [curve_final(x) for x in ret],
                                   "final_success": [curve_final(x) for x in c["eval_success"].T.tolist()],
                                   "advice_given": c["given"].tolist()}
        summary = {"status": "completed", "algo": "lectr", "env": self.info.name, "seed": self.seed,
                   "meta_reward": self.cfg.meta_reward, "wall_time_s": wall_time, "per_session": per_session}
        for name, values in per_session["lectr"].items():
            summary[name] = float(sum(values) / len(values))
        for key in ("discounted_return",):
            summary[f"final_{key}"] = float(curve_final(le[f"eval_{key}"].mean(1).tolist()))
            summary[f"auc_{key}"] = float(curve_auc(le[f"eval_{key}"].mean(1).tolist()))
        summary["auc_success"] = float(curve_auc(le["eval_success"].mean(1).tolist()))
        summary["frames"] = le["frames"][-1]
        steps = self.cfg.rounds * self.cfg.session_frames  # batched steps (each advances every session once)
        summary["meta_training_steps"] = steps
        summary["meta_training_seconds"] = self.meta_train_seconds
        if steps and self.meta_train_seconds > 0:
            summary["meta_training_steps_per_s"] = steps / self.meta_train_seconds
            summary["meta_training_session_steps_per_s"] = steps * self.cfg.sessions / self.meta_train_seconds
        (self.run_dir / "summary.json").write_text(json.dumps(summary, indent=2))
        self.table = comparison_table(per_session)
        (self.run_dir / "report.md").write_text(self.table)
        plot_comparison(curves, self.run_dir / "curve.png", f"LeCTR vs baselines on {self.info.name} (meta-test)")
        return summary

    @staticmethod
    def _append_csv(path: Path, row: dict) -> None:
        """One row of ``meta_train.csv``; its header is the first row's keys."""
        from dectl.train import MetricsFile

        file = MetricsFile(path, list(row))
        if not path.exists() or path.stat().st_size == 0:
            file.create()
        file.append(row)


Lectr.runner = LectrRun


def comparison_table(per_session: dict) -> str:
    """Markdown: LeCTR vs no teaching, mean [95% bootstrap CI] over the meta-test sessions, and Welch tests."""
    lines = ["| method | AUC return | final return | advice exchanged |", "|---|---|---|---|"]
    for method, v in per_session.items():
        cells = []
        for key in ("auc_return", "final_return", "advice_given"):
            m, lo, hi = bootstrap_ci(v[key])
            cells.append(f"{m:.3f} [{lo:.3f}, {hi:.3f}]" if key != "advice_given" else f"{m:.0f} [{lo:.0f}, {hi:.0f}]")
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


def plot_comparison(curves: dict, path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from dectl.stats import bootstrap_curve

    fig, axes = plt.subplots(1, 2, figsize=(10, 3.5))
    for ax, key, label in zip(axes, ("eval_return", "eval_success"), ("greedy return", "greedy success"),
                              strict=True):
        for method, c in curves.items():
            mean, lo, hi = bootstrap_curve(c[key].T.numpy())
            ax.plot(c["frames"], mean, label=method)
            ax.fill_between(c["frames"], lo, hi, alpha=0.2)
        ax.set_xlabel("frames per session")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
        ax.legend()
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
