"""Teaching scenarios where the team's knowledge differs (docs/SPEC.md §3.5, ``algo.knowledge``).

Every session of a batch may start its agents with knowledge of *that session's own task*: a team of fresh tabular
learners is first trained on the sessions' tasks for ``informed_frames`` steps with every agent playing an optimal
action (the domain's ``optimal_actions()``; ties uniformly), and each agent then keeps the values it learned at some
of the observations it visited:

* ``informed_peer`` — one agent per session, its role drawn per session, keeps a share ``informed_level`` of its
  visited observations; the others start fresh;
* ``split_knowledge`` — the observations are dealt out among the agents at random per session, and each agent keeps
  the share ``informed_level`` of its visited observations in its part: at some cells an agent is the one who knows,
  at others its teammate, so each must both teach and learn, and who teaches changes within a session.

An agent that knows something starts its exploration schedule at its end value (per-session ε). The draws (roles,
parts, kept observations) come from a generator of their own, seeded by the batch's seed: on the same seed every
method (LeCTR, each heuristic, each control) meets the same knowledge.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from algorithms.learners.kinds import make_team
from algorithms.tabular.learners import TabularLearner
from algorithms.tabular.team import TabularTeam
from algorithms.teaching.draws import Draws
from envs import make_env
from envs.base import GROUP, EnvInfo
from envs.capabilities import HasTaskFamily

KNOWLEDGE = ("auto", "none", "informed_peer", "split_knowledge")
SPLIT_DOMAINS = ("hallway",)
"""Domains whose agents share one task and observation space, so that knowledge of a cell can be split between
them (in Room each agent walks to its own goal; the repeated game has one observation)."""
INFORMED_BY_DEFAULT = ("hallway", "repeated_game")
"""Where ``knowledge=auto`` means informed_peer: every agent's task is the session's one task, so what the informed
agent knows is what its teammates need (in Room each agent walks to a goal of its own)."""
KNOWLEDGE_SEED_OFFSET = 3_331_000


def resolve(kind: str, env_name: str, tabular: bool) -> str:
    """``auto`` → informed_peer on the domains of ``INFORMED_BY_DEFAULT`` with tabular learners, else none."""
    if kind != "auto":
        return kind
    return "informed_peer" if tabular and env_name in INFORMED_BY_DEFAULT else "none"


@dataclass
class Knowledge:
    """What each session's agents start knowing: ``keep`` [B, n, observations] bool, the observations whose
    pre-trained values agent i keeps in session b; ``informed`` [B] the informed agent (informed_peer; −1 else)."""

    keep: torch.Tensor
    informed: torch.Tensor

    def knows(self) -> torch.Tensor:
        """[B, n] bool: the agent keeps some knowledge in that session."""
        return self.keep.any(-1)


def pretrain(cfg, env_cfg, info: EnvInfo, task: dict | None, sessions: int, seed: int, device) -> list:
    """Fresh tabular learners trained ``cfg.informed_frames`` steps on each session's own ``task`` with every agent
    playing an optimal action: the informed tables (per agent, [sessions, ...])."""
    rng = torch.Generator(device=device).manual_seed(seed)
    env = make_env(env_cfg, num_envs=sessions, device=device, seed=seed)
    if task is not None and isinstance(env, HasTaskFamily):
        env.assign_tasks(task)
    kinds = [cfg.learner.kind] * info.n_agents if not cfg.team else list(cfg.team)
    team = make_team(kinds, cfg.learner, info, sessions, device, rng, seed)
    oracle = Draws(rng)
    td = env.reset()
    for _ in range(cfg.informed_frames):
        td.set((GROUP, "action"), oracle.categorical(env.optimal_actions().float(), "advice"))
        out, td = env.step_and_maybe_reset(td)
        team.learn(out)
    return team.learners


def draw_knowledge(kind: str, level: float, visited: torch.Tensor, generator: torch.Generator) -> Knowledge:
    """Which visited observations ([B, n, observations] bool) each agent keeps under scenario ``kind``."""
    B, n, S = visited.shape
    dev = visited.device
    if kind == "informed_peer":
        informed = torch.randint(n, (B,), generator=generator, device=dev)
        candidate = visited & (torch.arange(n, device=dev).view(1, n, 1) == informed.view(B, 1, 1))
    else:
        informed = torch.full((B,), -1, dtype=torch.long, device=dev)
        rank = torch.rand(B, S, generator=generator, device=dev).argsort(-1).argsort(-1)  # a random deal
        owner = rank % n  # balanced parts: observation s belongs to agent owner[b, s]
        candidate = visited & (owner.unsqueeze(1) == torch.arange(n, device=dev).view(1, n, 1))
    return Knowledge(keep_share(candidate, level, generator), informed)


def keep_share(candidate: torch.Tensor, level: float, generator: torch.Generator) -> torch.Tensor:
    """A uniformly random ⌈level · count⌉ of each row's candidate observations ([..., S] bool)."""
    scores = torch.rand(candidate.shape, generator=generator, device=candidate.device).masked_fill(~candidate, 2.0)
    rank = scores.argsort(-1).argsort(-1)
    quota = torch.ceil(level * candidate.sum(-1, keepdim=True).float())
    return candidate & (rank < quota)


def give_knowledge(learners: list[TabularLearner], informed: list[TabularLearner], knowledge: Knowledge) -> None:
    """Each agent's learner starts from the informed tables at the observations it keeps, its ε schedule at its
    end where it keeps any."""
    knows = knowledge.knows()
    for i, (learner, source) in enumerate(zip(learners, informed, strict=True)):
        learner.transplant_rows(source, knowledge.keep[:, i])
        learner.head_start = torch.where(knows[:, i], learner.config.epsilon_frames, 0).to(learner.device)


def visited(learners: list[TabularLearner]) -> torch.Tensor:
    """[B, n, observations] bool: where each pre-trained learner has been."""
    return torch.stack([lrn.visits > 0 for lrn in learners], 1)


def prepare(cfg, env_cfg, info: EnvInfo, env, team, sessions: int, seed: int, device) -> Knowledge | None:
    """Give a batch's fresh ``team`` the knowledge of ``cfg.knowledge`` on the tasks of ``env`` (None: none)."""
    kind = resolve(cfg.knowledge, info.name, isinstance(team, TabularTeam) and cfg.pretrain_agent is None)
    if kind == "none":
        return None
    task = env.task if isinstance(env, HasTaskFamily) and env.family.config.active else None
    informed = pretrain(cfg, env_cfg, info, task, sessions, seed + KNOWLEDGE_SEED_OFFSET, device)
    rng = torch.Generator(device=device).manual_seed(seed + KNOWLEDGE_SEED_OFFSET + 1)
    knowledge = draw_knowledge(kind, cfg.informed_level, visited(informed), rng)
    give_knowledge(team.learners, informed, knowledge)
    return knowledge
