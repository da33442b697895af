"""Stochastic kernel-based finite-state automata (SK-FSA, docs/SPEC.md §3.10): controllers over continuous
observations, and the weighted kernel logistic regression (KLR) that learns their transitions.

Each agent i has N nodes. Node q draws its macro-action from a categorical f(a | q) and, when the agent's
macro-action ends with the continuous observation o, its next node from δ(q′ | q, o) =
(1 − ε_q)·softmax(Σ_m K(o, x_m)·W_q[m])[q′] + ε_q / N: kernel logistic regression with the RBF kernel
K(o, x) = exp(−‖o − x‖² / (2σ²)) on a kernel basis x_1…x_M of the agent's recent elite observations, weights
W_q [M, N] per node, and a stored share ε_q of the uniform distribution (maximal entropy injection; a KLR on a
kernel basis cannot represent the mixture itself). With no basis (M = 0) every δ is uniform.

:func:`fit_klr` maximizes the weighted log-likelihood Σ_j c_j log δ(y_j | q, o_j) − (λ/2)‖W_q‖² of every (run,
agent, node) problem at once by a batched L-BFGS (:func:`batched_lbfgs`), each problem with its own history and
line search, so a run's fit does not depend on the runs batched beside it. :func:`bundle_weights` gives the
queue's weights: with bundles b = 1 (oldest) … N_KLR, w₁ = (1 − α)^{N_KLR−1}, w_b = α(1 − α)^{N_KLR−b}, the
weights of N_KLR − 1 smoothed updates θ ← α·θ_b + (1 − α)·θ starting from bundle 1.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from algorithms.fsc.controllers import categorical_draws, entropy


def rbf(a: torch.Tensor, b: torch.Tensor, sigma: float) -> torch.Tensor:
    """K(a_p, b_m) [..., P, M] for points a [..., P, D] and b [..., M, D]."""
    return torch.exp(-0.5 * squared_distances(a, b) / sigma**2)


def squared_distances(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """‖a_p − b_m‖² [..., P, M], one coordinate at a time (exact, and several times faster than a reduction over
    a trailing dimension of 2)."""
    total = torch.zeros(*a.shape[:-1], b.shape[-2], dtype=torch.promote_types(a.dtype, b.dtype), device=a.device)
    for d in range(a.shape[-1]):
        total += (a[..., d].unsqueeze(-1) - b[..., d].unsqueeze(-2)).square_()
    return total


def bundle_weights(filled: int, alpha: float, dtype=torch.float64) -> torch.Tensor:
    """[filled] the weights of the queue's bundles, oldest first (module docstring); they sum to 1."""
    if filled < 1:
        return torch.zeros(0, dtype=dtype)
    b = torch.arange(1, filled + 1, dtype=dtype)
    w = alpha * (1 - alpha) ** (filled - b)
    w[0] = (1 - alpha) ** (filled - 1)
    return w


def klr_terms(W: torch.Tensor, K: torch.Tensor, targets: torch.Tensor, c: torch.Tensor,
              l2: float) -> tuple[torch.Tensor, torch.Tensor]:
    """The weighted log-likelihood of every problem [P, Q] and its gradient ∂/∂W [P, Q, M, N] in closed form,
    Kᵀ·(c ⊙ (Y − P)) − λW, from one pass over the logits: W [P, Q, M, N] the weights of each node q of problem p
    on its kernel basis, K [P, J, M] the kernel between the training inputs and the basis, targets [P, J] the next
    nodes taken, c [P, Q, J] each input's weight for node q (0: not from node q)."""
    logp = torch.log_softmax(torch.einsum("pjm,pqmn->pqjn", K, W), -1)
    onehot = torch.nn.functional.one_hot(targets, W.shape[-1]).to(W.dtype).unsqueeze(1)  # [P, 1, J, N]
    objective = (c.unsqueeze(-1) * onehot * logp).sum((-2, -1)) - 0.5 * l2 * W.pow(2).sum((-2, -1))
    residual = c.unsqueeze(-1) * (onehot - logp.exp())
    return objective, torch.einsum("pjm,pqjn->pqmn", K, residual) - l2 * W


def klr_objective(W: torch.Tensor, K: torch.Tensor, targets: torch.Tensor, c: torch.Tensor,
                  l2: float) -> torch.Tensor:
    """The weighted log-likelihood [P, Q] of :func:`klr_terms`."""
    return klr_terms(W, K, targets, c, l2)[0]


def klr_gradient(W: torch.Tensor, K: torch.Tensor, targets: torch.Tensor, c: torch.Tensor,
                 l2: float) -> torch.Tensor:
    """Its closed-form gradient [P, Q, M, N] of :func:`klr_terms`."""
    return klr_terms(W, K, targets, c, l2)[1]


def fit_klr(K: torch.Tensor, targets: torch.Tensor, c: torch.Tensor, nodes: int, l2: float,
            iterations: int = 100, tol: float = 1e-7) -> torch.Tensor:
    """The maximizing W [P, Q, M, N] (from W = 0, the uniform transitions) of :func:`klr_objective`."""
    P, J, M = K.shape
    Q = c.shape[1]
    shape = (P, Q, M, nodes)

    def loss_and_grad(x: torch.Tensor, rows: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """Both, negated, for the problems holding a row of ``rows`` (None: all)."""
        W = x.view(shape)
        blocks = slice(None) if rows is None else rows.view(P, Q).any(1)
        objective, grad = klr_terms(W[blocks], K[blocks], targets[blocks], c[blocks], l2)
        if rows is None:
            return -objective.view(-1), -grad.reshape(P * Q, -1)
        f, g = torch.zeros(P, Q, dtype=x.dtype, device=x.device), torch.zeros_like(W)
        f[blocks], g[blocks] = -objective, -grad
        return f.view(-1), g.view(P * Q, -1)

    x = torch.zeros(P * Q, M * nodes, dtype=K.dtype, device=K.device)
    if M == 0:
        return x.view(shape)
    return batched_lbfgs(loss_and_grad, x, iterations, tol).view(shape)


def batched_lbfgs(loss_and_grad, x: torch.Tensor, iterations: int, tol: float, history: int = 10) -> torch.Tensor:
    """Minimize R independent smooth functions at once: ``loss_and_grad(x [R, D], rows) -> (f [R], g [R, D])``,
    correct at least on the rows ``rows`` [R] bool (None: all; a line search asks only for the rows still
    searching). Each row has its own L-BFGS memory (``history`` pairs) and its own backtracking (Armijo) line
    search; a row stops once its gradient's max-norm is at most ``tol`` or its line search finds no decrease."""
    R, D = x.shape
    f, g = loss_and_grad(x)
    S = torch.zeros(R, history, D, dtype=x.dtype, device=x.device)
    Y = torch.zeros_like(S)
    rho = torch.zeros(R, history, dtype=x.dtype, device=x.device)
    stuck = torch.zeros(R, dtype=torch.bool, device=x.device)
    for _ in range(iterations):
        active = (g.abs().amax(-1) > tol) & ~stuck
        if not bool(active.any()):
            break
        q = g.clone()  # the two-loop recursion (empty pairs have rho = 0 and change nothing)
        a = torch.zeros(R, history, dtype=x.dtype, device=x.device)
        for k in range(history - 1, -1, -1):
            a[:, k] = rho[:, k] * (S[:, k] * q).sum(-1)
            q = q - a[:, k : k + 1] * Y[:, k]
        sy, yy = (S[:, -1] * Y[:, -1]).sum(-1), (Y[:, -1] * Y[:, -1]).sum(-1)
        gamma = torch.where(yy > 0, sy / yy.clamp(min=1e-300), torch.ones_like(sy))
        r = gamma.unsqueeze(-1) * q
        for k in range(history):
            b = rho[:, k] * (Y[:, k] * r).sum(-1)
            r = r + S[:, k] * (a[:, k] - b).unsqueeze(-1)
        direction = -r
        slope = (g * direction).sum(-1)
        steepest = slope >= 0  # not a descent direction: fall back to the gradient
        direction = torch.where(steepest.unsqueeze(-1), -g, direction)
        slope = torch.where(steepest, -(g * g).sum(-1), slope)
        step = torch.where(active, torch.ones_like(f), torch.zeros_like(f))
        first = ~(rho != 0).any(-1)  # no curvature yet: a first step of unit length
        step = torch.where(first & active, 1.0 / g.abs().amax(-1).clamp(min=1.0), step)
        pending = active.clone()
        x_new, f_new, g_new = x, f, g
        for _ in range(20):
            trial = x + step.unsqueeze(-1) * direction
            f_trial, g_trial = loss_and_grad(trial, pending)
            ok = pending & (f_trial <= f + 1e-4 * step * slope)
            x_new = torch.where(ok.unsqueeze(-1), trial, x_new)
            f_new = torch.where(ok, f_trial, f_new)
            g_new = torch.where(ok.unsqueeze(-1), g_trial, g_new)
            pending = pending & ~ok
            if not bool(pending.any()):
                break
            step = torch.where(pending, step * 0.5, step)
        moved = active & ~pending
        stuck = stuck | pending
        s, y = x_new - x, g_new - g
        sy = (s * y).sum(-1)
        keep = moved & (sy > 1e-12)
        S = torch.where(keep.view(-1, 1, 1), torch.cat([S[:, 1:], s.unsqueeze(1)], 1), S)
        Y = torch.where(keep.view(-1, 1, 1), torch.cat([Y[:, 1:], y.unsqueeze(1)], 1), Y)
        rho = torch.where(keep.view(-1, 1), torch.cat([rho[:, 1:], (1 / sy.clamp(min=1e-300)).unsqueeze(1)], 1), rho)
        x, f, g = x_new, f_new, g_new
        if not bool(moved.any()):
            break
    return x


@dataclass
class SKFSA:
    """Per seed-batched run one stochastic joint SK-FSA (module docstring); every tensor's leading dimension is the
    run (S), the next the agent (n)."""

    act: torch.Tensor
    """[S, n, N, A] f(a | q) (float64; an agent's missing actions have probability 0)."""
    basis: torch.Tensor
    """[S, n, M, D] the kernel basis (padded)."""
    basis_mask: torch.Tensor
    """[S, n, M] bool: which basis points exist."""
    weights: torch.Tensor
    """[S, n, N, M, N] W_q of every node."""
    mix: torch.Tensor
    """[S, n, N] ε_q, the uniform share of each node's transition function."""
    sigma: float
    n_actions: tuple[int, ...] = ()
    """Each agent's action count (() : every agent has all A)."""

    def action_mask(self) -> torch.Tensor:
        """[n, A] bool: which actions each agent has (not which have probability, which may be 0 at α = 1)."""
        n, A = self.act.shape[1], self.act.shape[-1]
        counts = torch.tensor(self.n_actions or (A,) * n, device=self.act.device)
        return torch.arange(A, device=self.act.device) < counts.unsqueeze(-1)

    @classmethod
    def uniform(cls, runs: int, n_actions: tuple[int, ...], nodes: int, obs_dim: int, sigma: float,
                device=None) -> SKFSA:
        A = max(n_actions)
        mask = (torch.arange(A, device=device) < torch.tensor(n_actions, device=device).unsqueeze(-1)).double()
        act = (mask / mask.sum(-1, keepdim=True)).view(1, len(n_actions), 1, A).expand(runs, -1, nodes, A).clone()
        n = len(n_actions)
        f64 = dict(dtype=torch.float64, device=device)
        return cls(act, torch.zeros(runs, n, 0, obs_dim, **f64), torch.zeros(runs, n, 0, dtype=torch.bool,
                                                                                  device=device),
                   torch.zeros(runs, n, nodes, 0, nodes, **f64), torch.zeros(runs, n, nodes, **f64), sigma,
                   tuple(n_actions))

    @property
    def nodes(self) -> int:
        return self.act.shape[2]

    def kernel(self, obs: torch.Tensor) -> torch.Tensor:
        """K(o, x_m) [S, B, n, M] for observations obs [S, B, n, D] (0 on padding)."""
        return rbf(obs.transpose(1, 2), self.basis, self.sigma).transpose(1, 2) * self.basis_mask.unsqueeze(1)

    def transitions(self, obs: torch.Tensor) -> torch.Tensor:
        """δ(q′ | q, o) [S, B, n, N, N] of every node for observations obs [S, B, n, D]."""
        S, n, N, M = self.weights.shape[:4]
        logits = torch.einsum("sbim,siqmk->sbiqk", self.kernel(obs), self.weights)
        mix = self.mix.view(S, 1, n, N, 1)
        return (1 - mix) * torch.softmax(logits, -1) + mix / N

    def flat_weights(self) -> torch.Tensor:
        """[S, n, M, N·N] every node's weights side by side, as :meth:`rows_at` multiplies them."""
        S, n, N, M = self.weights.shape[:4]
        return self.weights.permute(0, 1, 3, 2, 4).reshape(S, n, M, N * N)

    def rows_at(self, obs: torch.Tensor, node: torch.Tensor, where: torch.Tensor,
                flat: torch.Tensor | None = None) -> torch.Tensor:
        """δ(· | q, o) [S, B, n, N] of each agent's current node ``node`` [S, B, n] at obs [S, B, n, D], computed
        only ``where`` [S, B, n] (uniform elsewhere): per (run, agent), the kernel rows of those episodes only.
        ``flat``: :meth:`flat_weights`, where a caller steps many times with the same controller."""
        S, B, n = node.shape
        N, M = self.nodes, self.basis.shape[2]
        flat = self.flat_weights() if flat is None else flat
        out = torch.full((S, B, n, N), 1.0 / N, dtype=self.act.dtype, device=self.act.device)
        if M == 0:
            return out
        for s in range(S):
            for i in range(n):
                rows = where[s, :, i].nonzero().squeeze(-1)
                if rows.numel() == 0:
                    continue
                k = rbf(obs[s, rows, i], self.basis[s, i], self.sigma) * self.basis_mask[s, i]
                logits = k @ flat[s, i]  # [rows, (q, q′)]
                q = node[s, rows, i]
                mine = logits.view(-1, N, N).gather(1, q.view(-1, 1, 1).expand(-1, 1, N)).squeeze(1)
                mix = self.mix[s, i, q].unsqueeze(-1)
                out[s, rows, i] = (1 - mix) * torch.softmax(mine, -1) + mix / N
        return out

    def entropies(self) -> tuple[torch.Tensor, torch.Tensor]:
        """Normalized entropies (1 = uniform): of each node's action distribution [S, n, N] and of its transition
        function averaged over the agent's kernel points [S, n, N] (1 where there is no basis yet)."""
        A_i = self.action_mask().sum(-1).double().view(1, -1, 1)
        h_act = entropy(self.act) / A_i.log().clamp(min=1e-300)
        N = self.nodes
        if self.basis.shape[2] == 0 or N == 1:
            return h_act, torch.ones_like(h_act)
        at_basis = self.transitions(self.basis.permute(0, 2, 1, 3).contiguous())  # [S, M, n, N, N]: agent i's points
        h = entropy(at_basis) / math.log(N)  # [S, M, n, N]
        w = self.basis_mask.transpose(1, 2).unsqueeze(-1).double()  # [S, M, n, 1]
        h_next = (h * w).sum(1) / w.sum(1).clamp(min=1)
        return h_act, torch.where(self.basis_mask.any(-1, keepdim=True), h_next, torch.ones_like(h_next))

    def state_dict(self) -> dict:
        return {"act": self.act, "basis": self.basis, "basis_mask": self.basis_mask, "weights": self.weights,
                "mix": self.mix, "sigma": self.sigma, "n_actions": list(self.n_actions)}

    @classmethod
    def from_state(cls, state: dict) -> SKFSA:
        return cls(state["act"], state["basis"], state["basis_mask"], state["weights"], state["mix"],
                   float(state["sigma"]), tuple(state.get("n_actions", ())))

    def select(self, runs: torch.Tensor) -> SKFSA:
        return SKFSA(self.act[runs], self.basis[runs], self.basis_mask[runs], self.weights[runs], self.mix[runs],
                     self.sigma, self.n_actions)


class SKFSAPolicy:
    """Executes run s's SK-FSA in the s-th of S equal consecutive blocks of B episodes, every agent drawing its next
    node and macro-action by inverse CDF from its block's generator; only the agents whose macro-action ended
    (``decide``) move on and act anew. Records each decision for the search: the node left, the observation, the
    node entered and the action chosen (:class:`Decisions`)."""

    def __init__(self, fsc: SKFSA, episodes: int, generators: list[torch.Generator], record: int = 0):
        self.fsc, self.gens = fsc, generators
        S, n = fsc.act.shape[:2]
        self.S, self.n, self.Bs = S, n, episodes // S
        dev = fsc.act.device
        self.node = torch.zeros(S, self.Bs, n, dtype=torch.long, device=dev)
        self.last = torch.zeros(S, self.Bs, n, dtype=torch.long, device=dev)
        self.flat = fsc.flat_weights()
        self.record = Decisions.empty(S, self.Bs, n, record, fsc.basis.shape[-1], dev) if record else None

    def _uniforms(self, *shape: int) -> torch.Tensor:
        return torch.stack([torch.rand((self.Bs, *shape), generator=g, dtype=torch.float64, device=self.node.device)
                            for g in self.gens])

    def act(self, obs: torch.Tensor, is_init: torch.Tensor, decide: torch.Tensor) -> torch.Tensor:
        """obs [B, n, D], is_init [B], decide [B, n] → actions [B, n]."""
        S, Bs, n = self.S, self.Bs, self.n
        obs = obs.view(S, Bs, n, -1).double()
        init = is_init.view(S, Bs, 1).expand(S, Bs, n)
        decide = decide.view(S, Bs, n) | init
        moved = categorical_draws(self.fsc.rows_at(obs, self.node, decide & ~init, self.flat), self._uniforms(n))
        before = self.node
        self.node = torch.where(init, torch.zeros_like(moved), torch.where(decide, moved, self.node))
        act_rows = self.fsc.act.unsqueeze(1).expand(S, Bs, *self.fsc.act.shape[1:])
        act_rows = act_rows.gather(3, self.node.view(S, Bs, n, 1, 1).expand(S, Bs, n, 1, act_rows.shape[-1]))
        action = categorical_draws(act_rows.squeeze(3), self._uniforms(n))
        self.last = torch.where(decide, action, self.last)
        if self.record is not None:
            self.record.add(decide, init, before, obs, self.node, self.last)
        return self.last.view(S * Bs, n)


@dataclass
class Decisions:
    """Every agent's decisions in every episode, [S, B, n, K]: k = 0 the start (no transition), then one per ended
    macro-action."""

    start: torch.Tensor
    """The node left (−1 at k = 0)."""
    obs: torch.Tensor
    """[S, B, n, K, D] the observation the transition read."""
    end: torch.Tensor
    """The node entered."""
    action: torch.Tensor
    """The macro-action chosen in it."""
    valid: torch.Tensor
    count: torch.Tensor
    """[S, B, n] decisions so far."""

    @classmethod
    def empty(cls, S: int, B: int, n: int, K: int, D: int, device) -> Decisions:
        long = dict(dtype=torch.long, device=device)
        return cls(torch.full((S, B, n, K), -1, **long), torch.zeros(S, B, n, K, D, dtype=torch.float64,
                                                                     device=device),
                   torch.zeros(S, B, n, K, **long), torch.zeros(S, B, n, K, **long),
                   torch.zeros(S, B, n, K, dtype=torch.bool, device=device), torch.zeros(S, B, n, **long))

    def add(self, decide, init, start, obs, end, action) -> None:
        K = self.valid.shape[-1]
        self.count = torch.where(init, torch.zeros_like(self.count), self.count)
        write = decide & (self.count < K)
        k = self.count.clamp(max=K - 1).unsqueeze(-1)
        for table, value in ((self.start, torch.where(init, -1, start)), (self.end, end), (self.action, action)):
            table.scatter_(-1, k, torch.where(write, value, table.gather(-1, k).squeeze(-1)).unsqueeze(-1))
        self.obs.scatter_(-2, k.unsqueeze(-1).expand(*k.shape, obs.shape[-1]),
                          torch.where(write.unsqueeze(-1), obs, self.obs.gather(
                              -2, k.unsqueeze(-1).expand(*k.shape, obs.shape[-1])).squeeze(-2)).unsqueeze(-2))
        self.valid.scatter_(-1, k, (write | self.valid.gather(-1, k).squeeze(-1)).unsqueeze(-1))
        self.count = self.count + write.long()
