"""A batch of B independent LeCTR sessions (docs/SPEC.md §3.5): each session one environment slot, a team of
fresh task-level learners and its own advising accounting, all stepped as tensors in one call.

``step(policies, learn_advisers)`` acts (each learner's intended action, then advising by LeCTR's policies or a
heuristic adviser), steps the environment and updates the task-level learners; with ``learn_advisers`` it also
measures the step's meta-reward around that update (``meta_rewards.py``), stores one meta-transition per session and
trains the advising policies every ``update_every`` steps. Where the domain draws a task per session
(``envs/task_family.py``), the evaluation and rollout batches play each session's own task. ``diagnostics()``: what
the advising did since the batch began (rates per student and step; agreement of advice with the teacher's greedy
action, the student's greedy action and, where the domain knows it, an optimal action). With
``random_streams=separate`` the advisers draw from a generator of their own, so that on the same seed the learners of
every method see the same random numbers until advice changes what they do.
"""

from __future__ import annotations

from collections.abc import Callable

import torch

from algorithms.learners.kinds import make_team, team_kinds
from algorithms.learners.team import observation_index
from algorithms.teaching.advising import Adviser, AdvisingProtocol
from algorithms.teaching.draws import Draws
from algorithms.teaching.lectr import knowledge
from algorithms.teaching.lectr.config import LectrConfig
from algorithms.teaching.lectr.meta_rewards import META_REWARDS, StepExperience
from algorithms.teaching.lectr.policies import AdvisingPolicies, MetaActions
from envs import make_env
from envs.base import GROUP, EnvInfo
from envs.capabilities import HasOptimalActions, HasTaskFamily
from envs.evaluation import evaluate

ADVISER_SEED_OFFSET = 7_919_000  # the advisers' generator under random_streams=separate: seed + this
DIAGNOSTICS = ("student_steps", "requested", "advised", "teacher_told", "agree_teacher", "student_told",
               "agree_student", "agree_optimal", "knows_optimal", "all_advised", "all_agree")


def _value_of(q: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
    """q [B, A] at ``action`` [B] (clamped to the actions q has)."""
    return q.gather(-1, action.clamp(max=q.shape[-1] - 1).unsqueeze(-1)).squeeze(-1)


class SessionBatch:
    """B independent sessions: one environment slot, a team of fresh learners and advising accounting each."""

    def __init__(self, cfg: LectrConfig, env_cfg, info: EnvInfo, sessions: int, seed: int, device,
                 pretrained: dict | None = None, measure: bool = True):
        self.cfg, self.env_cfg, self.info, self.B, self.device = cfg, env_cfg, info, sessions, device
        self.rng = torch.Generator(device=device)  # the learners' (and the environment's resets') random numbers
        self.rng.manual_seed(seed)
        self.adviser_rng = self.rng  # the advisers': meta-actions, heuristics, controls
        if cfg.random_streams == "separate":
            self.adviser_rng = torch.Generator(device=device)
            self.adviser_rng.manual_seed(seed + ADVISER_SEED_OFFSET)
        self.draws = Draws(self.adviser_rng, cfg.shared_sampling)  # every adviser's random choices
        kinds = team_kinds(cfg.team, cfg.learner.kind, info.n_agents, info.name)
        self.team = make_team(kinds, cfg.learner, info, sessions, device, self.rng, seed)
        if pretrained is not None:
            self.team.learners[cfg.pretrain_agent].transplant(pretrained)
        self.protocol = AdvisingProtocol(self.team, sessions, cfg.budget, cfg.cost, cfg.priority, True, None,
                                         device)
        self.env = make_env(env_cfg, num_envs=sessions, device=device, seed=seed)
        self.knowledge = knowledge.prepare(cfg, env_cfg, info, self.env, self.team, sessions, seed, device)
        self.eval_env = self._session_env(env_cfg, cfg.eval_episodes, seed + 1)
        self.seed = seed
        self.meta_epsilon = 0.0  # meta-exploration of LeCTR's policies (set per round by the procedure)
        self.counts = {k: torch.zeros((), device=device) for k in DIAGNOSTICS}
        self.pending: list[tuple[torch.Tensor, ...]] = []  # meta-transitions since the last adviser update
        self.td = self.env.reset()
        self.meta_reward = (META_REWARDS[cfg.meta_reward].from_config(cfg, self.greedy_rollout)
                            if measure else None)  # what step(learn_advisers) needs

    def greedy_rollout(self, episodes: int) -> Callable[[], torch.Tensor]:
        """An estimator of each session's mean greedy discounted return [B] over ``episodes`` fresh episodes per
        session, each on its session's task (JVG's Ĵ)."""
        rollouts = self._session_env(self.env_cfg, episodes, self.seed + 2)
        return lambda: self.greedy_return(rollouts, self.seed + 2)

    def _session_env(self, env_cfg, per_session: int, seed: int):
        """``per_session`` episodes for each session, consecutive, on that session's task."""
        env = make_env(env_cfg, num_envs=self.B * per_session, device=self.device, seed=seed)
        if isinstance(self.env, HasTaskFamily) and self.env.family.config.active:
            env.assign_tasks({k: v.repeat_interleave(per_session, 0) for k, v in self.env.task.items()})
        return env

    # ------------------------------------------------------------------ values
    def values(self, td, pairs, following=None) -> tuple[torch.Tensor, torch.Tensor]:
        """Own values [B, n, A] and each pair's teacher values at the student's observation [B, P, A] (zero-padded,
        the teacher's restricted to the actions both have), at the step's observations or, given ``following``
        (the TensorDict the next step starts from), at its observations after the step's update."""
        team = self.team
        if following is not None:
            value = team.next_values(td, following)
        else:
            index = observation_index(td)
            value = lambda j, i: team.values(j, i, index[:, i])  # noqa: E731
        B, A = td.batch_size[0], self.info.max_actions
        own = torch.zeros(B, self.info.n_agents, A, device=self.device)
        for i, lrn in enumerate(team.learners):
            own[:, i, : lrn.n_actions] = value(i, i)
        teacher = torch.zeros(B, len(pairs), A, device=self.device)
        for p, (i, j) in enumerate(pairs):
            common = min(team.learners[i].n_actions, team.learners[j].n_actions)
            teacher[:, p, :common] = value(j, i)[:, :common]
        return own, teacher

    def greedy_policy(self, td):
        td.set((GROUP, "action"), self.team.act(td, False))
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
        intended = self.team.act(td, True)
        obs = observation_index(td)
        self.draws.next_step(self.B, self.device)
        if isinstance(policies, AdvisingPolicies):
            own, teach = self.values(td, policies.pairs)
            s_obs, p_obs = policies.meta_obs(td.get((GROUP, "observation")), own, teach)
            request, advice = policies.sample(s_obs, p_obs, self.draws, self.meta_epsilon)
            adviser = MetaActions(request, advice, policies.pairs, policies.A)
        else:
            adviser = policies
        step = self.protocol.step(adviser, obs, intended)
        self._count(obs, step)
        td.set((GROUP, "action"), step.action)
        out, self.td = self.env.step_and_maybe_reset(td)
        self.team.stage(out)
        if not learn_advisers:
            self.team.learn(out)
            return {}
        if self.meta_reward is None:
            raise RuntimeError("this session batch was built without a meta-reward (measure=False)")
        experience = StepExperience(self.team, obs, intended, step)
        before = self.meta_reward.before(experience)
        self.team.learn(out)
        reward = self.meta_reward.after(experience, before) - cfg.cost * step.advised.float().sum(1)
        # the next meta-observation is where the next step starts: after an episode's end, the reset's
        own2, teach2 = self.values(out, policies.pairs, following=self.td)
        s_next, p_next = policies.meta_obs(self.td.get((GROUP, "observation")), own2, teach2)
        self.pending.append((s_obs, p_obs, request, advice, reward, s_next, p_next))
        logs = {"meta_reward": float(reward.mean())}
        if len(self.pending) >= cfg.update_every:
            batch = [torch.cat(parts) for parts in zip(*self.pending, strict=True)]
            self.pending.clear()
            logs.update(policies.update(*batch, generator=self.adviser_rng))
        return logs

    def _count(self, obs: torch.Tensor, step) -> None:
        """Accumulate the advising diagnostics of this step (before the environment moves)."""
        c, advised = self.counts, step.advised
        c["student_steps"] += advised.numel()
        c["requested"] += step.requested.sum()
        c["advised"] += advised.sum()
        every = advised.all(1)  # every student advised: did they all get the same label?
        c["all_advised"] += every.sum()
        c["all_agree"] += (every & (step.action == step.action[:, :1]).all(1)).sum()
        optimal = self.env.optimal_actions() if isinstance(self.env, HasOptimalActions) else None
        team = self.team
        for i, student in enumerate(team.learners):
            a = step.action[:, i]
            own = team.values(i, i, obs[:, i])
            told = advised[:, i] & (own.max(-1).values > own.min(-1).values)  # a greedy action to agree with
            c["student_told"] += told.sum()
            c["agree_student"] += (told & (_value_of(own, a) == own.max(-1).values)).sum()
            for j, teacher in enumerate(team.learners):
                if j != i:
                    q = team.values(j, i, obs[:, i])[:, : min(student.n_actions, teacher.n_actions)]
                    told = advised[:, i] & (step.teacher[:, i] == j) & (q.max(-1).values > q.min(-1).values)
                    c["teacher_told"] += told.sum()
                    c["agree_teacher"] += (told & (_value_of(q, a) == q.max(-1).values)).sum()
            if optimal is not None:
                c["agree_optimal"] += (advised[:, i] & optimal[:, i].gather(-1, a.unsqueeze(-1)).squeeze(-1)).sum()
        c["knows_optimal"] += float(optimal is not None)

    def diagnostics(self) -> dict[str, float]:
        """Request and advice rates per student and step; the share of advice that is an optimal action (NaN where
        the domain does not know them), and that is a greedy action of the teacher / of the student, counted where
        those values are not all equal (an untrained table has no greedy action to follow); and, on the steps where
        every student was advised, the share where all got the same label (``advice_agreement``: how far the
        advisers move the students in lockstep)."""
        c = {k: float(v) for k, v in self.counts.items()}
        steps = max(c["student_steps"], 1.0)
        share = lambda k, of: c[k] / c[of] if c[of] else float("nan")  # noqa: E731
        return {"request_rate": c["requested"] / steps, "advice_rate": c["advised"] / steps,
                "agree_teacher_greedy": share("agree_teacher", "teacher_told"),
                "agree_student_greedy": share("agree_student", "student_told"),
                "agree_optimal": share("agree_optimal", "advised") if c["knows_optimal"] else float("nan"),
                "advice_agreement": share("all_agree", "all_advised")}
