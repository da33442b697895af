"""Action selection shared by every learner: valid actions, greedy with random tie-breaking, ε-greedy, linear
schedules.

TorchRL's ``EGreedyModule`` draws from the global random generator with one ε per call; DecTL's learners draw from
their own ``torch.Generator`` (one stream per learner, so that a seed fixes a learner's every decision whatever else
runs in the process) and mask each agent's own action set, hence this one helper.
"""

from __future__ import annotations

import torch

from envs.base import EnvInfo


def valid_actions(info: EnvInfo, device=None) -> torch.Tensor:
    """[n, max_actions] bool: which actions each agent has (agents may have fewer than the maximum)."""
    counts = torch.tensor(info.n_actions, device=device)
    return torch.arange(info.max_actions, device=device) < counts.unsqueeze(-1)


def linear_schedule(start: float, end: float, duration: int, step: int) -> float:
    """Linear interpolation from ``start`` to ``end`` over ``duration`` steps, then constant."""
    if duration <= 0:
        return end
    return start + (end - start) * min(1.0, step / duration)


def greedy(q: torch.Tensor, valid: torch.Tensor, generator: torch.Generator) -> torch.Tensor:
    """Argmax over the last dim of ``q`` among ``valid`` actions, ties broken uniformly at random."""
    q = q.masked_fill(~valid, -torch.inf)
    best = q == q.max(-1, keepdim=True).values
    scores = torch.rand(q.shape, generator=generator, device=q.device) + best.float()
    return scores.argmax(-1)


def random_valid(valid: torch.Tensor, shape: torch.Size | tuple[int, ...], generator: torch.Generator) -> torch.Tensor:
    """Uniformly random actions of shape ``shape`` among ``valid`` [..., A] (broadcast against ``shape + (A,)``)."""
    scores = torch.rand(*shape, valid.shape[-1], generator=generator, device=valid.device)
    return scores.masked_fill(~valid, -1.0).argmax(-1)


def epsilon_greedy(q: torch.Tensor, valid: torch.Tensor, epsilon: float | torch.Tensor,
                   generator: torch.Generator) -> torch.Tensor:
    """Greedy actions over ``q`` [..., A] among ``valid``, each replaced with probability ε by a uniformly random
    valid action (ε = 0: greedy; a tensor ε: one per action drawn, e.g. per session)."""
    action = greedy(q, valid, generator)
    if not isinstance(epsilon, torch.Tensor) and epsilon <= 0:
        return action
    explore = torch.rand(action.shape, generator=generator, device=action.device) < epsilon
    return torch.where(explore, random_valid(valid, action.shape, generator), action)
