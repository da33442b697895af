"""Controls of every LeCTR comparison (docs/SPEC.md §3.5): advisers that rule out the trivial explanations of a
learned teaching result.

=================  =====================================================================================
fixed_advice       every student requests at every step; the teacher always advises one fixed action — the
                   label whose constant play succeeds most often over the meta-training tasks (the constant a
                   memorizing adviser finds; :func:`best_fixed_action`)
teacher_greedy     every student requests at every step; the teacher always advises argmax Q_T(o_S)
random_advice      request and advice uniformly at random over LeCTR's meta-actions (request or not; each
                   action both agents have, or no advice) — an untrained, uniform advising policy
=================  =====================================================================================
"""

from __future__ import annotations

import torch

from algorithms.teaching.advising import Adviser, PairView, StudentView, teacher_action
from algorithms.teaching.draws import Draws
from dectl.schema import ConfigError
from envs import make_env
from envs.base import GROUP
from envs.capabilities import HasOptimalActions

CONTROLS = ("fixed_advice", "teacher_greedy", "random_advice")


class TeacherGreedy(Adviser):
    def __init__(self, draws: Draws):
        self.draws = draws

    def request(self, view: StudentView) -> torch.Tensor:
        return torch.ones_like(view.intended, dtype=torch.bool)

    def advise(self, view: PairView):
        return torch.ones_like(view.student.intended, dtype=torch.bool), teacher_action(view, self.draws)


class FixedAdvice(TeacherGreedy):
    def __init__(self, action: int):
        self.action = action

    def advise(self, view: PairView):
        give = torch.ones_like(view.student.intended, dtype=torch.bool)
        return give, torch.full_like(view.student.intended, self.action)


class RandomAdvice(Adviser):
    def __init__(self, draws: Draws):
        self.draws = draws

    def request(self, view: StudentView) -> torch.Tensor:
        return self.draws.bernoulli(0.5, "request", view.intended.shape, view.intended.device)

    def advise(self, view: PairView):
        common = view.q.shape[-1]
        choice = self.draws.categorical(torch.ones(view.q.shape[0], common + 1, device=view.q.device), "advice")
        return choice < common, choice.clamp(max=common - 1)


def best_fixed_action(env_cfg, episodes: int = 256, seed: int = 0) -> int:
    """The action label whose constant play by every agent succeeds most often on ``episodes`` slots of ``env_cfg``
    (its meta-training tasks: the best single answer on average over them), among the labels every agent has."""
    return best_label(constant_play(env_cfg, episodes, seed))


def best_label(success: list[float]) -> int:
    return max(range(len(success)), key=success.__getitem__)


def constant_play(env_cfg, episodes: int = 256, seed: int = 0) -> list[float]:
    """Per label every agent has: the share of ``episodes`` slots of ``env_cfg`` whose first episode succeeds when
    every agent always plays that label."""
    env = make_env(env_cfg, num_envs=episodes, seed=seed)
    if not isinstance(env, HasOptimalActions):
        raise ConfigError(f"fixed_advice needs a domain that knows its optimal actions (env={env.info.name} does not; "
                          "hallway, room and repeated_game do).")
    return [constant_success(env, label) for label in range(min(env.info.n_actions))]


def constant_success(env, label: int) -> float:
    """Share of ``env``'s slots whose first episode succeeds when every agent always plays ``label``."""
    B = env.batch_size[0]
    td, ended, won = env.reset(), torch.zeros(B, dtype=torch.bool), torch.zeros(B, dtype=torch.bool)
    for _ in range(env.info.horizon):
        td.set((GROUP, "action"), torch.full((B, env.info.n_agents), label, dtype=torch.long))
        out, td = env.step_and_maybe_reset(td)
        done = out.get(("next", "done")).view(-1) & ~ended
        won |= done & out.get(("next", "success")).view(-1)
        ended |= done
    return float(won.float().mean())


def make_control(name: str, fixed_action: int | None, draws: Draws) -> Adviser:
    if name == "fixed_advice":
        if fixed_action is None:
            raise ValueError("fixed_advice needs its action (best_fixed_action)")
        return FixedAdvice(fixed_action)
    return TeacherGreedy(draws) if name == "teacher_greedy" else RandomAdvice(draws)
