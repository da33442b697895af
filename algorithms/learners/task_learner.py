"""One agent's task-level learner (docs/SPEC.md §3.4–3.5), batched over ``sessions`` independent sessions.

Episode b of a batch of B belongs to session b // (B / sessions), and each session has its own statistics: a
learner of shape [sessions, observations, ...] is still one tensor. Every kind's per-agent learner is a
:class:`TaskLearner`: it knows its agent's observation count ``n_obs`` (1 where the domain has none to count) and
action count ``n_actions``, counts the frames each session has seen (its exploration schedule's clock), and keeps
per session and observation the visit counts and the moving average of |δ| — the confidence ψ(s) that the AdHoc
advisers (Silva et al. 2017) read. How a learner acts and learns is its team's (``team.py``).
"""

from __future__ import annotations

from typing import ClassVar

import torch


def session_rows(batch: int, sessions: int, device) -> torch.Tensor:
    """Session of each of ``batch`` episodes: [B] (episode b -> b // (B / sessions))."""
    if sessions == 1:
        return torch.zeros(batch, dtype=torch.long, device=device)
    return torch.arange(batch, device=device) // (batch // sessions)


class TaskLearner:
    """Agent's learner over ``sessions`` sessions. ``config`` is the team's ``LearnerConfig``
    (``algorithms/learners/kinds.py``); ``confidence`` False skips the visit counts and |δ| averages."""

    kind: ClassVar[str] = ""
    summary: ClassVar[str] = ""
    """What the kind is, in a few words (the help text of ``algo.learner.kind``)."""

    def __init__(self, config, n_obs: int, n_actions: int, gamma: float, sessions: int = 1, device="cpu",
                 generator: torch.Generator | None = None, confidence: bool = True):
        self.config, self.n_obs, self.n_actions, self.gamma = config, n_obs, n_actions, gamma
        self.sessions, self.device = sessions, torch.device(device)
        self.rng = generator or torch.Generator(device=self.device)
        self.tracks_confidence = confidence  # visit counts and |δ| averages (what advisers read)
        self.visits = torch.zeros(sessions, n_obs, device=self.device)
        self.td_avg = torch.zeros(sessions, n_obs, device=self.device)
        self.frames = 0
        self._offsets: dict[int, torch.Tensor] = {}  # batch size -> first table row of each episode's session

    def _rows(self, obs_index: torch.Tensor) -> torch.Tensor:
        batch = obs_index.shape[0]
        if batch not in self._offsets:
            self._offsets[batch] = session_rows(batch, self.sessions, self.device) * self.n_obs
        return self._offsets[batch] + obs_index

    def _count(self, obs_index: torch.Tensor) -> None:
        self.frames += obs_index.shape[0] // self.sessions

    def _record(self, rows: torch.Tensor, delta: torch.Tensor) -> None:
        """Visit counts and the moving average of |δ| (set to |δ| on the first visit)."""
        if not self.tracks_confidence:
            return
        visits, avg = self.visits.view(-1), self.td_avg.view(-1)
        visits.index_add_(0, rows, torch.ones_like(delta))
        rate = torch.where(visits[rows] <= 1, 1.0, self.config.td_ema)
        avg.index_add_(0, rows, rate * (delta.abs() - avg[rows]))

    def confidence(self, obs_index: torch.Tensor, use_td: bool) -> torch.Tensor:
        """ψ(s) of the AdHoc advisers: √visits(s), divided by the recent mean |δ| at s when ``use_td``."""
        rows = self._rows(obs_index)
        psi = self.visits.view(-1)[rows].sqrt()
        if use_td:
            psi = psi / self.td_avg.view(-1)[rows].clamp(min=1e-6)
        return psi

    def _tables(self) -> dict[str, torch.Tensor]:
        return {"visits": self.visits, "td_avg": self.td_avg}

    def state_dict(self) -> dict:
        return {"frames": self.frames, **{k: v.clone() for k, v in self._tables().items()}}

    def load_state_dict(self, state: dict) -> None:
        self.frames = int(state["frames"])
        for key, table in self._tables().items():
            table.copy_(state[key])
