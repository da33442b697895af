"""Per-agent recurrent Q-networks with parameters stacked along the agent dimension (SPEC.md §3.1).

    obs → Linear(32) → Linear(64) → LSTM(64) → Linear(32) → |A|, leaky-ReLU between layers

Every weight has a leading agent dimension [n, ...], so all agents run in one batched call (``einsum`` over
``[..., n, in] × [n, in, out]``) while agent i's outputs depend only on agent i's parameters and inputs. TorchRL's
``LSTMModule`` and ``torch.nn.LSTM`` hold one parameter set per module and cannot carry a different one per agent in
a single call, hence the small LSTM cell written here. ``share_params=True`` keeps one parameter set (dimension 1)
broadcast over agents.
"""

from __future__ import annotations

import math

import torch
from torch import nn


class AgentLinear(nn.Module):
    """y[..., i, :] = x[..., i, :] @ W[i] + b[i] for each agent i (or one shared W when ``groups`` = 1)."""

    def __init__(self, groups: int, n_in: int, n_out: int):
        super().__init__()
        bound = 1.0 / math.sqrt(n_in)
        self.weight = nn.Parameter(torch.empty(groups, n_in, n_out).uniform_(-bound, bound))
        self.bias = nn.Parameter(torch.empty(groups, n_out).uniform_(-bound, bound))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if self.weight.shape[0] == 1:
            return x @ self.weight[0] + self.bias[0]
        return torch.einsum("...ni,nio->...no", x, self.weight) + self.bias


class AgentLSTMCell(nn.Module):
    """An LSTM cell with per-agent parameters; gates in PyTorch's order (input, forget, cell, output)."""

    def __init__(self, groups: int, n_in: int, hidden: int):
        super().__init__()
        self.hidden = hidden
        self.input = AgentLinear(groups, n_in, 4 * hidden)
        self.recurrent = AgentLinear(groups, hidden, 4 * hidden)

    def forward(self, x, state):
        h, c = state
        i, f, g, o = (self.input(x) + self.recurrent(h)).chunk(4, -1)
        c = torch.sigmoid(f) * c + torch.sigmoid(i) * torch.tanh(g)
        h = torch.sigmoid(o) * torch.tanh(c)
        return h, c


class RecurrentQNetwork(nn.Module):
    """Q-values of n agents from their own observation histories.

    ``forward(obs [B, T, n, obs_dim], state=(h, c) [B, n, H] or None, reset [B, T, n] bool or None)`` returns
    ``(q [B, T, n, |A|], (h, c))``; ``reset[:, t]`` zeroes the state before step t (episode starts).
    """

    def __init__(self, n_agents: int, obs_dim: int, n_actions: int, share_params: bool = False,
                 hidden: tuple[int, int, int, int] = (32, 64, 64, 32), negative_slope: float = 0.01):
        super().__init__()
        g = 1 if share_params else n_agents
        h1, h2, h_lstm, h3 = hidden
        self.n_agents, self.hidden = n_agents, h_lstm
        self.encoder = nn.ModuleList([AgentLinear(g, obs_dim, h1), AgentLinear(g, h1, h2)])
        self.lstm = AgentLSTMCell(g, h2, h_lstm)
        self.head = nn.ModuleList([AgentLinear(g, h_lstm, h3), AgentLinear(g, h3, n_actions)])
        self.slope = negative_slope

    def initial_state(self, batch: int, device=None) -> tuple[torch.Tensor, torch.Tensor]:
        z = torch.zeros(batch, self.n_agents, self.hidden, device=device)
        return z, z.clone()

    def forward(self, obs, state=None, reset=None):
        B, T = obs.shape[:2]
        act = nn.functional.leaky_relu
        x = obs
        for layer in self.encoder:
            x = act(layer(x), self.slope)
        h, c = state if state is not None else self.initial_state(B, obs.device)
        outs = []
        for t in range(T):
            if reset is not None:
                keep = (~reset[:, t]).unsqueeze(-1).to(h.dtype)
                h, c = h * keep, c * keep
            h, c = self.lstm(x[:, t], (h, c))
            outs.append(h)
        y = act(torch.stack(outs, 1), self.slope)
        return self.head[1](act(self.head[0](y), self.slope)), (h, c)
