"""Where an adviser's random choices come from (docs/SPEC.md §3.5, ``algo.shared_sampling``).

:class:`Draws` gives every random decision of the advisers — LeCTR's meta-actions, the controls' and heuristics'
random requests, advice and tie-breaking — a uniform number u and turns it into a choice by inverse CDF: category k
is chosen when u falls in its slice of [0, 1). Independent draws (the default) take a fresh u per actor and
decision from the advisers' generator. With ``shared=True`` the session's actors read one u per step and purpose
(one for the students' requests, one for the teachers' advice, one each for the heuristics' give/tie decisions),
drawn by ``next_step`` before anyone acts: a correlated-randomness device agreed before execution. Each actor's
marginal distribution is unchanged (u is uniform whatever the others do); two actors with the same distribution
then make the same choice, which is what lets two students be kept in lockstep.
"""

from __future__ import annotations

import torch

PURPOSES = ("request", "advice", "give", "tie")
"""One shared uniform per session and step for each: students' requests, teachers' advice (LeCTR's two meta-actions),
a heuristic teacher's decision to give, a tie-break among equally good actions."""


class Draws:
    """Uniforms for the advisers of ``sessions`` sessions, independent or shared per step (module docstring)."""

    def __init__(self, generator: torch.Generator, shared: bool = False):
        self.rng, self.shared = generator, shared
        self._u: torch.Tensor | None = None

    def next_step(self, sessions: int, device) -> None:
        """Draw this step's shared uniforms [purposes, sessions] (independent draws need none)."""
        if self.shared:
            self._u = torch.rand(len(PURPOSES), sessions, generator=self.rng, device=device)

    def uniform(self, purpose: str, shape: torch.Size | tuple[int, ...], device) -> torch.Tensor:
        """u of ``shape`` (its first dimension the sessions): fresh per entry, or the step's one u per session."""
        if not self.shared:
            return torch.rand(shape, generator=self.rng, device=device)
        if self._u is None or self._u.shape[1] != shape[0]:
            raise RuntimeError("shared draws read before next_step() for this batch of sessions")
        u = self._u[PURPOSES.index(purpose)]
        return u.view(-1, *([1] * (len(shape) - 1))).expand(shape)

    def categorical(self, weights: torch.Tensor, purpose: str) -> torch.Tensor:
        """One category per row of ``weights`` [..., K] (non-negative, not all zero), by inverse CDF."""
        cdf = weights.cumsum(-1)
        u = self.uniform(purpose, weights.shape[:-1], weights.device) * cdf[..., -1]
        return (cdf <= u.unsqueeze(-1)).sum(-1).clamp(max=weights.shape[-1] - 1)

    def greedy(self, q: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
        """Argmax of ``q`` [..., A] among ``valid``, ties broken uniformly (by the ``tie`` uniform)."""
        q = q.masked_fill(~valid, -torch.inf)
        return self.categorical((q == q.max(-1, keepdim=True).values).float(), "tie")

    def bernoulli(self, p: torch.Tensor | float, purpose: str, shape, device) -> torch.Tensor:
        """u < p."""
        return self.uniform(purpose, shape, device) < p
