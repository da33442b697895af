"""Per-agent recurrent Q-networks with parameters stacked along the agent dimension (SPEC.md §3.1).

    obs → Linear(32) → Linear(64) → LSTM(64) → Linear(32) → |A|, leaky-ReLU between layers

Every weight has a leading agent dimension [n, ...] and agents are the batch dimension of every matrix product
(``[n, rows, in] @ [n, in, out]``), so all agents run in one call while agent i's outputs depend only on agent i's
parameters and inputs. TorchRL's ``LSTMModule`` and ``torch.nn.LSTM`` hold one parameter set per module and cannot
carry a different one per agent in a single call, hence the small LSTM written here; its input projection is
computed for all steps at once, so a step costs one matrix product and a few element-wise ops. With
``share_params=True`` the agent dimension of every weight is 1 and broadcasts.

``forward(..., weights=...)`` takes the parameters as a name → tensor mapping (e.g. a target-network copy), which
is how the loss evaluates online and target networks without swapping modules' parameters.
"""

from __future__ import annotations

import math

import torch
from torch import nn

LAYERS = ("enc1", "enc2", "lstm_in", "lstm_rec", "head1", "head2")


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
        self.n_agents, self.hidden, self.slope = n_agents, h_lstm, negative_slope
        shapes = {"enc1": (obs_dim, h1), "enc2": (h1, h2), "lstm_in": (h2, 4 * h_lstm),
                  "lstm_rec": (h_lstm, 4 * h_lstm), "head1": (h_lstm, h3), "head2": (h3, n_actions)}
        for name, (n_in, n_out) in shapes.items():
            bound = 1.0 / math.sqrt(n_in if name != "lstm_rec" else h_lstm)
            self.register_parameter(f"{name}_w", nn.Parameter(torch.empty(g, n_in, n_out).uniform_(-bound, bound)))
            self.register_parameter(f"{name}_b", nn.Parameter(torch.empty(g, 1, n_out).uniform_(-bound, bound)))

    def initial_state(self, batch: int, device=None) -> tuple[torch.Tensor, torch.Tensor]:
        z = torch.zeros(batch, self.n_agents, self.hidden, device=device)
        return z, z.clone()

    def forward(self, obs, state=None, reset=None, weights=None):
        w = weights if weights is not None else dict(self.named_parameters())
        B, T, n, _ = obs.shape
        H = self.hidden

        def linear(x, name):
            return torch.baddbmm(w[f"{name}_b"], x, w[f"{name}_w"]) if w[f"{name}_w"].shape[0] == n else \
                torch.matmul(x, w[f"{name}_w"]) + w[f"{name}_b"]

        act = nn.functional.leaky_relu
        x = obs.permute(2, 0, 1, 3).reshape(n, B * T, -1)  # agents first: [n, B·T, d]
        x = act(linear(x, "enc1"), self.slope)
        x = act(linear(x, "enc2"), self.slope)
        gates_in = linear(x, "lstm_in").view(n, B, T, 4 * H)
        if state is None:
            h = c = torch.zeros(n, B, H, device=obs.device)
        else:
            h, c = state[0].transpose(0, 1), state[1].transpose(0, 1)
        keep = None if reset is None else (~reset).permute(2, 0, 1).unsqueeze(-1).to(obs.dtype)  # [n, B, T, 1]
        outs = []
        for t in range(T):
            if keep is not None:
                h, c = h * keep[:, :, t], c * keep[:, :, t]
            gates = gates_in[:, :, t] + linear(h, "lstm_rec")
            i, f, g, o = gates.chunk(4, -1)  # PyTorch's gate order
            c = torch.sigmoid(f) * c + torch.sigmoid(i) * torch.tanh(g)
            h = torch.sigmoid(o) * torch.tanh(c)
            outs.append(h)
        y = act(torch.stack(outs, 2).view(n, B * T, H), self.slope)
        q = linear(act(linear(y, "head1"), self.slope), "head2")
        return q.view(n, B, T, -1).permute(1, 2, 0, 3), (h.transpose(0, 1), c.transpose(0, 1))
