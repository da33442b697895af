"""Per-agent recurrent Q-networks with parameters stacked along the agent dimension (docs/SPEC.md §3.1).

    obs → Linear(32) → Linear(64) → LSTM(64) → Linear(32) → |A|, leaky-ReLU between layers

All parameters live in one tensor ``flat`` [n, P] (agent i's row is agent i's network; ``share_params=True`` makes
it [1, P], and the agents then become extra rows of one shared network). Every layer is a batched matrix product
with the agents as the batch dimension (``[n, rows, in] @ [n, in, out]``), so all agents run in one call while agent
i's outputs depend only on row i. TorchRL's ``LSTMModule`` and ``torch.nn.LSTM`` hold one parameter set per module
and cannot carry a different one per agent in a single call, hence the small LSTM written here (PyTorch's equations,
gates ordered i, f, o, g so that one sigmoid covers three of them; input and recurrent biases as ``torch.nn.LSTM``).

On CPU an update is many small operations, so by default (``backward="written"``) the differentiable path is one
``autograd.Function`` with the backward pass written out (fewer, larger operations than autograd's graph of the
unrolled LSTM; checked against finite differences), and one flat parameter makes the optimizer step and gradient
clipping single-tensor operations. ``backward="autograd"`` runs the same function, :func:`forward_autograd`, as
ordinary differentiable operations (``nn.LSTMCell``'s equations on the stacked parameters) for every pass — acting,
burn-in and learning — and lets autograd derive the gradient: the path to edit when changing the network (the written-out backward must then be re-derived, or left
off); ``tests/test_dec_hdrqn.py`` keeps the two paths equal in values and gradients.
"""

from __future__ import annotations

import math

import torch
from torch import nn

_leaky_backward = torch.ops.aten.leaky_relu_backward
_tanh_backward = torch.ops.aten.tanh_backward
_sigmoid_backward_into = torch.ops.aten.sigmoid_backward.grad_input  # (grad, σ, grad_input=out): grad · σ · (1 − σ)
_tanh_backward_into = torch.ops.aten.tanh_backward.grad_input  # (grad, tanh, grad_input=out): grad · (1 − tanh²)
BACKWARDS = ("written", "autograd")


class RecurrentQNetwork(nn.Module):
    """Q-values of n agents from their own observation histories.

    ``forward(obs [B, T, n, obs_dim], state=(h, c) [B, n, H] or None, reset [B, T, n] bool or None)`` returns
    ``(q [B, T, n, |A|], (h, c))``; ``reset[:, t]`` zeroes the state before step t (episode starts).
    ``weights={"flat": t}`` evaluates another parameter set; ``constant={"flat": t}`` evaluates a second one in the
    same call without gradient (e.g. the target network): the agent dimension of the outputs then holds the n agents
    under ``weights`` followed by the n agents under ``constant`` (whose outputs carry no gradient, not even to their
    initial state), and ``state`` may be [B, n, H] (used for both) or [B, 2n, H].
    """

    def __init__(self, n_agents: int, obs_dim: int, n_actions: int, share_params: bool = False,
                 hidden: tuple[int, int, int, int] = (32, 64, 64, 32), negative_slope: float = 0.01,
                 backward: str = "written"):
        super().__init__()
        if backward not in BACKWARDS:
            raise ValueError(f"backward must be one of {BACKWARDS} (got {backward!r})")
        self.backward = backward
        groups = 1 if share_params else n_agents
        h1, h2, h_lstm, h3 = hidden
        self.n_agents, self.hidden, self.slope = n_agents, h_lstm, negative_slope
        shapes = {"enc1": (obs_dim, h1), "enc2": (h1, h2), "lstm_in": (h2, 4 * h_lstm),
                  "lstm_rec": (h_lstm, 4 * h_lstm), "head1": (h_lstm, h3), "head2": (h3, n_actions)}
        self.layout: list[tuple[str, tuple[int, int]]] = []  # (name, (rows, cols)) in the order of ``flat``
        chunks = []
        for name, (n_in, n_out) in shapes.items():
            bound = 1.0 / math.sqrt(n_in if name != "lstm_rec" else h_lstm)
            for suffix, shape in (("w", (n_in, n_out)), ("b", (1, n_out))):
                self.layout.append((f"{name}_{suffix}", shape))
                chunks.append(torch.empty(groups, shape[0] * shape[1]).uniform_(-bound, bound))
        self.flat = nn.Parameter(torch.cat(chunks, 1))
        self._views: tuple[int, dict[str, torch.Tensor]] | None = None
        self._scratch: tuple[torch.Tensor, dict[str, torch.Tensor]] | None = None

    def initial_state(self, batch: int, device=None) -> tuple[torch.Tensor, torch.Tensor]:
        z = torch.zeros(batch, self.n_agents, self.hidden, device=device)
        return z, z.clone()

    def unflatten(self, flat: torch.Tensor) -> dict[str, torch.Tensor]:
        """name → view [groups, rows, cols] into a flat parameter tensor. The views of the module's own ``flat``
        are kept (they follow in-place optimizer updates and are rebuilt if the storage moves)."""
        if flat is not self.flat:
            return self._slice(flat)
        if self._views is None or self._views[0] != flat.data_ptr():
            self._views = (flat.data_ptr(), self._slice(flat))
        return self._views[1]

    def _slice(self, flat: torch.Tensor, detach: bool = True) -> dict[str, torch.Tensor]:
        out, offset = {}, 0
        source = flat.detach() if detach else flat
        for name, (rows, cols) in self.layout:
            out[name] = source[:, offset : offset + rows * cols].view(-1, rows, cols)
            offset += rows * cols
        return out

    def _stacked(self, flat: torch.Tensor, constant: torch.Tensor) -> dict[str, torch.Tensor]:
        """Views of [flat; constant] in a scratch tensor the module keeps (one copy per call, no new slicing)."""
        shape = (flat.shape[0] + constant.shape[0], flat.shape[1])
        if self._scratch is None or self._scratch[0].shape != shape or self._scratch[0].dtype != flat.dtype \
                or self._scratch[0].device != flat.device:
            both = flat.new_empty(shape)
            self._scratch = (both, self._slice(both))
        torch.cat([flat.detach(), constant.detach()], out=self._scratch[0])
        return self._scratch[1]

    def forward(self, obs, state=None, reset=None, weights=None, constant=None):
        flat = self.flat if weights is None else weights["flat"]
        extra = None if constant is None else constant["flat"]
        B, T, n, d = obs.shape
        g = flat.shape[0]
        fold = g == 1 and n > 1  # shared parameters: agents become rows of one network
        copies = 1 if extra is None else 2  # with constant rows, every agent is evaluated twice

        def to_rows(x):  # [B, copies·n, ...] → [G, rows, ...]
            x = x.transpose(0, 1)
            return x.reshape(copies, n * B, *x.shape[2:]) if fold else x

        def twice(x, dim):
            return x if copies == 1 else torch.cat([x, x], dim)

        x = twice(obs, 2).permute(2, 1, 0, 3)  # [copies·n, T, B, d]
        if fold:
            x = x.view(copies, n, T, B, d).transpose(1, 2).reshape(copies, T, n * B, d)
        h = c = keep = None
        if state is not None:
            h, c = (to_rows(s if s.shape[1] == copies * n else twice(s, 1)) for s in state)
        if reset is not None:
            keep = (~twice(reset, 2)).permute(2, 1, 0).unsqueeze(-1).to(obs.dtype)  # [copies·n, T, B, 1]
            if fold:
                keep = keep.view(copies, n, T, B, 1).transpose(1, 2).reshape(copies, T, n * B, 1)
        x = x.contiguous()
        differentiable = torch.is_grad_enabled() and (flat.requires_grad or (h is not None and h.requires_grad))
        if self.backward == "autograd":  # every pass, acting included: the one function to edit
            both = flat if extra is None else torch.cat([flat, extra.detach()])
            q, h, c = forward_autograd(self, self._slice(both, detach=False), x, h, c, keep, n_grad=flat.shape[0])
        elif differentiable:
            w = self.unflatten(flat) if extra is None else self._stacked(flat, extra)
            q, h, c = _RecurrentQ.apply(flat, x, h, c, keep, self, w)
        else:
            w = self.unflatten(flat) if extra is None else self._stacked(flat, extra)
            q, h, c, _ = _run(self, w, x, h, c, keep, save=False)

        def from_rows(y):  # [G, rows, ...] → [B, copies·n, ...]
            return (y.reshape(copies * n, B, *y.shape[2:]) if fold else y).transpose(0, 1)

        if fold:  # [copies, T, n·B, A] → [copies·n, T, B, A]
            q = q.view(copies, T, n, B, -1).transpose(1, 2).reshape(copies * n, T, B, -1)
        return q.permute(2, 1, 0, 3), (from_rows(h), from_rows(c))


def _run(net: RecurrentQNetwork, w: dict[str, torch.Tensor], x, h, c, keep, save: bool):
    """The forward pass on rows, with the parameter views ``w`` [G, ...]: x [G, T, R, d], state [G, R, H] or None,
    keep [G, T, R, 1] or None. Returns q [G, T, R, A], the final state and (if ``save``) what the backward needs."""
    G, T, R, d = x.shape
    H, slope = net.hidden, net.slope
    leaky = nn.functional.leaky_relu
    a1 = leaky(torch.baddbmm(w["enc1_b"], x.view(G, T * R, d), w["enc1_w"]), slope)
    a2 = leaky(torch.baddbmm(w["enc2_b"], a1, w["enc2_w"]), slope)
    gates_in = torch.baddbmm(w["lstm_in_b"] + w["lstm_rec_b"], a2, w["lstm_in_w"]).view(G, T, R, 4 * H)
    new = lambda width: torch.empty(G, T, R, width, dtype=x.dtype, device=x.device)  # noqa: E731
    act, cell, tanh_cell, y = new(4 * H), new(H), new(H), new(H)  # per step: σ(i, f, o) | tanh(g), c, tanh c, h
    h0, c0 = h, c
    for t in range(T):
        if keep is not None and h is not None:
            h, c = h * keep[:, t], c * keep[:, t]
        gates = gates_in[:, t] if h is None else torch.baddbmm(gates_in[:, t], h, w["lstm_rec_w"])
        a = act[:, t]
        torch.sigmoid(gates[..., : 3 * H], out=a[..., : 3 * H])
        torch.tanh(gates[..., 3 * H :], out=a[..., 3 * H :])
        i, f, o, g = a.chunk(4, -1)
        if c is None:
            torch.mul(i, g, out=cell[:, t])
        else:
            torch.addcmul(i * g, f, c, out=cell[:, t])
        torch.tanh(cell[:, t], out=tanh_cell[:, t])
        torch.mul(o, tanh_cell[:, t], out=y[:, t])
        h, c = y[:, t], cell[:, t]
    a3 = leaky(y.view(G, T * R, H), slope)
    a4 = leaky(torch.baddbmm(w["head1_b"], a3, w["head1_w"]), slope)
    q = torch.baddbmm(w["head2_b"], a4, w["head2_w"]).view(G, T, R, -1)
    saved = (x, a1, a2, a3, a4, act, cell, tanh_cell, y, h0, c0) if save else None
    return q, h, c, saved


def forward_autograd(net: RecurrentQNetwork, w: dict[str, torch.Tensor], x, h, c, keep, n_grad: int):
    """``_run``'s function as plain differentiable operations (``nn.LSTMCell``'s equations per parameter row):
    autograd derives its gradient. Rows from ``n_grad`` on (constant parameter rows) get no gradient, not even
    through their initial state."""
    G, T, R, d = x.shape
    H = net.hidden
    if n_grad < G and h is not None:
        h, c = torch.cat([h[:n_grad], h[n_grad:].detach()]), torch.cat([c[:n_grad], c[n_grad:].detach()])

    def leaky(z):
        return nn.functional.leaky_relu(z, net.slope)

    a1 = leaky(torch.baddbmm(w["enc1_b"], x.view(G, T * R, d), w["enc1_w"]))
    a2 = leaky(torch.baddbmm(w["enc2_b"], a1, w["enc2_w"]))
    gates_in = torch.baddbmm(w["lstm_in_b"] + w["lstm_rec_b"], a2, w["lstm_in_w"]).view(G, T, R, 4 * H)
    outputs = []
    for t in range(T):
        if keep is not None and h is not None:
            h, c = h * keep[:, t], c * keep[:, t]
        gates = gates_in[:, t] if h is None else torch.baddbmm(gates_in[:, t], h, w["lstm_rec_w"])
        i, f, o = torch.sigmoid(gates[..., : 3 * H]).chunk(3, -1)
        g = torch.tanh(gates[..., 3 * H :])
        c = i * g if c is None else f * c + i * g
        h = o * torch.tanh(c)
        outputs.append(h)
    a3 = leaky(torch.stack(outputs, 1).view(G, T * R, H))
    a4 = leaky(torch.baddbmm(w["head1_b"], a3, w["head1_w"]))
    q = torch.baddbmm(w["head2_b"], a4, w["head2_w"]).view(G, T, R, -1)
    return q, h, c


class _RecurrentQ(torch.autograd.Function):
    """``_run`` with its backward pass written out: gradients w.r.t. the flat parameters (the first k = len(flat)
    parameter rows; further rows in ``w`` are constants) and the initial state. Everything that does not depend on
    the backward recursion is computed for all steps at once."""

    @staticmethod
    def forward(ctx, flat, x, h0, c0, keep, net, w):
        q, h, c, saved = _run(net, w, x, h0, c0, keep, save=True)
        ctx.set_materialize_grads(False)
        ctx.net, ctx.optional, ctx.rows = net, (keep is not None, h0 is not None), x.shape[0]
        none = torch.empty(0)
        ctx.save_for_backward(flat, keep if keep is not None else none, *saved[:-2],
                              *(saved[-2:] if h0 is not None else (none, none)))
        return q, h, c

    @staticmethod
    def backward(ctx, gq, gh_out, gc_out):
        net, slope, H = ctx.net, ctx.net.slope, ctx.net.hidden
        saved = ctx.saved_tensors
        has_keep, has_state = ctx.optional
        flat, all_rows = saved[0], ctx.rows
        k = flat.shape[0]  # gradients for the first k rows only
        keep, x, a1, a2, a3, a4, act, cell, tanh_cell, y, h0, c0 = (t[:k] if t.numel() else t for t in saved[1:])
        gq = gq if gq is None else gq[:k]
        gh_out = gh_out if gh_out is None else gh_out[:k]
        gc_out = gc_out if gc_out is None else gc_out[:k]
        w = net.unflatten(flat)
        G, T, R, d = x.shape
        grads = {}

        def linear_backward(name, inp, g_out, need_input=True):
            grads[f"{name}_w"] = torch.bmm(inp.transpose(1, 2), g_out)
            grads[f"{name}_b"] = g_out.sum(1, keepdim=True)
            return torch.bmm(g_out, w[f"{name}_w"].transpose(1, 2)) if need_input else None

        if gq is None:
            gq = torch.zeros(G, T * R, w["head2_w"].shape[-1], dtype=x.dtype, device=x.device)
        gq = gq.reshape(G, T * R, -1)
        g = _leaky_backward(linear_backward("head2", a4, gq), a4, slope, True)
        gy = _leaky_backward(linear_backward("head1", a3, g), a3, slope, True).view(G, T, R, H)
        # the state entering each step (after resets) and the step-wise factors of the gate gradients
        first = (h0, c0) if has_state else (torch.zeros_like(y[:, 0]),) * 2
        h_in = torch.cat([first[0].unsqueeze(1), y[:, :-1]], 1)
        c_in = torch.cat([first[1].unsqueeze(1), cell[:, :-1]], 1)
        if has_keep:
            h_in, c_in = h_in * keep, c_in * keep
        i, f, o, g = act.chunk(4, -1)
        factor = torch.empty_like(act)  # ∂(cell or h)/∂(pre-activation gate), per gate: [i, f, o, g]
        fi, ff, fo, fg = factor.chunk(4, -1)
        _sigmoid_backward_into(g, i, grad_input=fi)
        _sigmoid_backward_into(c_in, f, grad_input=ff)
        _sigmoid_backward_into(tanh_cell, o, grad_input=fo)
        _tanh_backward_into(i, g, grad_input=fg)
        d_cell_dh = _tanh_backward(o, tanh_cell)  # ∂c-gradient per unit h-gradient: o · (1 − tanh² c)
        f_keep = f * keep if has_keep else f
        d_gates = torch.empty_like(act)
        gh, gc = gh_out, gc_out
        rec_wt = w["lstm_rec_w"].transpose(1, 2)
        for t in reversed(range(T)):
            dh = gy[:, t] if gh is None else gy[:, t] + gh
            dc = dh * d_cell_dh[:, t] if gc is None else torch.addcmul(gc, dh, d_cell_dh[:, t])
            dg = d_gates[:, t]
            torch.mul(dc.unsqueeze(2), factor[:, t].view(G, R, 4, H), out=dg.view(G, R, 4, H))
            torch.mul(dh, factor[:, t, :, 2 * H : 3 * H], out=dg[..., 2 * H : 3 * H])
            if t > 0 or has_state:
                gh = torch.bmm(dg, rec_wt)
                gh = gh * keep[:, t] if has_keep else gh
                gc = dc * f_keep[:, t]
        d_flat = d_gates.view(G, T * R, 4 * H)
        grads["lstm_rec_w"] = torch.bmm(h_in.view(G, T * R, H).transpose(1, 2), d_flat)
        g = linear_backward("lstm_in", a2, d_flat)
        grads["lstm_rec_b"] = grads["lstm_in_b"]
        g = _leaky_backward(linear_backward("enc2", a1, _leaky_backward(g, a2, slope, True)), a1, slope, True)
        linear_backward("enc1", x.view(G, T * R, d), g, need_input=False)
        g_flat = torch.cat([grads[name].reshape(G, -1) for name, _ in net.layout], 1)
        need_state = has_state and (ctx.needs_input_grad[2] or ctx.needs_input_grad[3])
        if need_state and k < all_rows:  # constant rows: zero gradients
            pad = lambda t: torch.cat([t, t.new_zeros(all_rows - k, *t.shape[1:])])  # noqa: E731
            gh, gc = pad(gh), pad(gc)
        return g_flat, None, gh if need_state else None, gc if need_state else None, None, None, None
