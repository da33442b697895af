"""The value of joint finite-state controllers (docs/SPEC.md §3.7): exact on an explicit model, or by Monte Carlo
rollouts on any batched domain.

**Exact** (:func:`exact_value`): on the product space of the model's state and every agent's controller state
zᵢ = (node, action-table column) — the column is the last observation (at first the start symbol |Ωᵢ|) for a
Mealy controller, 0 for Moore — the
value of K controllers at once: finite horizon h by backward recursion V_t = R_π + γ·P_π V_{t+1}, infinite horizon by
the batched linear solve (I − γP_π)V = R_π; the value is Σ_s b₀(s)·V(s, z₀). Refused in one sentence above
:data:`EXACT_STATES` product states per controller (the Monte Carlo evaluator serves any size).

**Monte Carlo** (:class:`RolloutEvaluator`): K controllers × M rollouts in one batch of a ``BatchedDecPOMDP``
(episode b runs controller b // M), with the return the learners' curves use (``envs.evaluation``: discounted
return Σγᵗrₜ, or γ per primitive step at the decision epochs of a Dec-POSMDP that reports its epochs' durations;
``discounted_returns``, the environment's dynamics without the TensorDicts); returns each controller's mean and its
standard error. Each call draws fresh episodes from a
seed derived from the run's seed and a salt (the iteration), so a resumed search repeats its rollouts exactly.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import torch

from algorithms.fsc.controllers import (
    ControllerSpace,
    FSCBatch,
    FSCPolicy,
    StochasticFSC,
    StochasticFSCPolicy,
)
from dectl.schema import ConfigError
from envs import make_env
from envs.base import GROUP, BatchedDecPOMDP
from envs.evaluation import discounted_returns, evaluate
from envs.explicit_models import ExplicitModel, joint_parts, strides

EXACT_STATES = 4096
"""Largest product space (model states × joint controller states) the exact evaluator solves per controller."""
CHUNK_ENTRIES = 1 << 24
"""Entries of the largest intermediate tensor of one chunk of controllers (float64: 128 MB)."""


def product_size(model: ExplicitModel, fsc: FSCBatch | StochasticFSC) -> int:
    space = fsc.space
    return model.n_states * (space.nodes * space.columns) ** space.n_agents


def check_exact(model: ExplicitModel, fsc: FSCBatch | StochasticFSC) -> None:
    size = product_size(model, fsc)
    if size > EXACT_STATES:
        raise ConfigError(f"exact evaluation of these controllers needs a product space of {size:,} states (the cap "
                          f"is {EXACT_STATES:,}): use the Monte Carlo evaluator (algo.evaluator=mc).")


def _joint_tables(model: ExplicitModel, fsc: FSCBatch):
    """Per controller: the joint action a(z) [K, Z], the next joint controller state δ(z, o) [K, Z, W] and the
    initial state z₀ (int) of the joint controller-state space."""
    space, flat = fsc.space, fsc.flat()
    K, n, C = flat.act.shape[0], space.n_agents, space.columns
    lay = _layout(model, space, flat.act.device)
    act_z = flat.act.reshape(K, n, lay.Zi)  # z_i = node·C + column
    next_z = flat.next * C + lay.column  # [K, n, N, O]: the next node, and (Mealy) the observation as its column
    a_strides, z_strides = strides(model.n_actions), strides((lay.Zi,) * n)
    joint_action = sum(act_z[:, i, lay.z_digits[:, i]] * a_strides[i] for i in range(n))
    q_digits = torch.div(lay.z_digits, C, rounding_mode="floor")  # [Z, n] the nodes
    delta = sum(next_z[:, i][:, q_digits[:, i]][:, :, lay.o_digits[:, i]] * z_strides[i] for i in range(n))
    return joint_action, delta, lay.z0


class _Layout(NamedTuple):
    Zi: int
    """Controller states of one agent: nodes × action-table columns."""
    z_digits: torch.Tensor
    """[Z, n] each joint controller state's per-agent states."""
    o_digits: torch.Tensor
    """[W, n] each joint observation's per-agent observations."""
    column: torch.Tensor
    """[O] the action-table column an observation gives (itself for Mealy, 0 for Moore)."""
    z0: int
    """The initial joint controller state: node 0, and (Mealy) the start symbol as the column."""


def _layout(model: ExplicitModel, space: ControllerSpace, device) -> _Layout:
    n, Zi = space.n_agents, space.nodes * space.columns
    z_digits = joint_parts(torch.arange(Zi**n, device=device), (Zi,) * n)
    o_digits = joint_parts(torch.arange(math.prod(model.n_obs), device=device), model.n_obs)
    column = torch.arange(space.O, device=device) if space.mealy else torch.zeros(space.O, dtype=torch.long,
                                                                                 device=device)
    start = model.n_obs if space.mealy else (0,) * n
    z0 = sum(start[i] * strides((Zi,) * n)[i] for i in range(n))
    return _Layout(Zi, z_digits, o_digits, column, z0)


def _in_chunks(model: ExplicitModel, fsc, horizon: int | None, entries, value) -> torch.Tensor:
    """``value(model, chunk, finite, horizon)`` over chunks of ``fsc``'s controllers, each of at most
    :data:`CHUNK_ENTRIES` intermediate entries (``entries(finite)`` per controller), concatenated."""
    check_exact(model, fsc)
    finite = model.finite if horizon is None else True
    horizon = model.horizon if horizon is None else horizon
    chunk = max(1, CHUNK_ENTRIES // entries(finite))
    return torch.cat([value(model, fsc.select(slice(i, i + chunk)), finite, horizon)
                      for i in range(0, fsc.count, chunk)])


@torch.no_grad()
def exact_value(model: ExplicitModel, fsc: FSCBatch, horizon: int | None = None) -> torch.Tensor:
    """The value [K] (float64) of every joint controller of ``fsc`` (any leading shape, flattened) from b₀: over
    ``horizon`` steps (default the model's, when it is finite-horizon), or infinite-horizon discounted."""
    S, W = model.n_states, math.prod(model.n_obs)
    Z = (fsc.space.nodes * fsc.space.columns) ** fsc.space.n_agents
    return _in_chunks(model, fsc.flat(), horizon, lambda finite: S * Z * S * W + (0 if finite else (S * Z) ** 2),
                      _exact_chunk)


def _exact_chunk(model: ExplicitModel, fsc: FSCBatch, finite: bool, horizon: int) -> torch.Tensor:
    device = fsc.act.device
    b0, T, O, R = (x.to(device) for x in (model.b0, model.T, model.O, model.R))  # noqa: E741
    joint_action, delta, z0 = _joint_tables(model, fsc)
    K, Z = joint_action.shape
    S, W = model.n_states, delta.shape[-1]
    reward = R[:, joint_action].permute(1, 0, 2)  # [K, S, Z]
    moves = T[:, joint_action].permute(1, 0, 2, 3).unsqueeze(-1) * O[joint_action].unsqueeze(1)  # [K, S, Z, S', W]
    if finite:
        V = torch.zeros(K, S, Z, dtype=torch.float64, device=device)
        where = delta.reshape(K, 1, Z * W).expand(K, S, Z * W)
        for _ in range(horizon):
            after = V.gather(2, where).view(K, S, Z, W).permute(0, 2, 1, 3)  # [K, Z, S', W]: V(s', δ(z, o))
            V = reward + model.gamma * (moves * after.unsqueeze(1)).sum((-2, -1))
    else:
        P = torch.zeros(K, S, Z, S, Z, dtype=torch.float64, device=device)
        P.scatter_add_(-1, delta.view(K, 1, Z, 1, W).expand(K, S, Z, S, W), moves)
        A = torch.eye(S * Z, dtype=torch.float64, device=device) - model.gamma * P.view(K, S * Z, S * Z)
        V = torch.linalg.solve(A, reward.reshape(K, S * Z, 1)).view(K, S, Z)
    return (b0.view(1, S) * V[:, :, z0]).sum(-1)


@torch.no_grad()
def exact_value_stochastic(model: ExplicitModel, fsc: StochasticFSC, horizon: int | None = None) -> torch.Tensor:
    """The value [K] (float64) of every stochastic joint controller of ``fsc`` from b₀, as :func:`exact_value`:
    V(s, z) = Σ_a π(a|z)·[R(s, a) + γ·Σ_{s′,o} T(s′|s, a)·O(o|a, s′)·Σ_{z′} η(z′|z, o)·V(s′, z′)], every agent's
    action and next node drawn independently from its own rows."""
    fsc.check()
    S, W, A = model.n_states, math.prod(model.n_obs), math.prod(model.n_actions)
    Z = (fsc.space.nodes * fsc.space.columns) ** fsc.space.n_agents
    return _in_chunks(model, fsc, horizon, lambda finite: Z * W * Z + A * S * Z * (S + Z) + (S * Z) ** 2,
                      _stochastic_chunk)


def _stochastic_tables(model: ExplicitModel, fsc: StochasticFSC):
    """Per controller: π(a|z) [K, Z, A] over joint actions, η(z′|z, o) [K, Z, W, Z] and the initial state z₀."""
    space, device = fsc.space, fsc.act.device
    K, n, C = fsc.count, space.n_agents, space.columns
    Zi, z_digits, o_digits, column, z0 = _layout(model, space, device)
    a_digits = joint_parts(torch.arange(math.prod(model.n_actions), device=device), model.n_actions)  # [A, n]
    z = torch.arange(Zi, device=device)
    z_node, z_col = torch.div(z, C, rounding_mode="floor"), z % C  # each controller state's node and column
    pi = torch.ones(K, 1, 1, dtype=torch.float64, device=device)
    eta = torch.ones(K, 1, 1, 1, dtype=torch.float64, device=device)
    for i in range(n):
        act_i = fsc.act[:, i].reshape(K, Zi, space.A)  # z_i = node·C + column
        pi = pi * act_i[:, z_digits[:, i]][:, :, a_digits[:, i]]
        # η_i(z′ | z, o) = next_i(q′ | q, o)·[c′ = the column o gives]
        eta_i = fsc.next[:, i][:, z_node][:, :, :, z_node] * (z_col.view(1, 1, -1) == column.view(1, -1, 1))
        eta = eta * eta_i[:, z_digits[:, i]][:, :, o_digits[:, i]][:, :, :, z_digits[:, i]]
    return pi, eta, z0


def _stochastic_chunk(model: ExplicitModel, fsc: StochasticFSC, finite: bool, horizon: int) -> torch.Tensor:
    device = fsc.act.device
    b0, T, O, R = (x.to(device) for x in (model.b0, model.T, model.O, model.R))  # noqa: E741
    pi, eta, z0 = _stochastic_tables(model, fsc)
    K, Z = pi.shape[:2]
    S = model.n_states
    reward = torch.einsum("kza,sa->ksz", pi, R)
    if finite:
        V = torch.zeros(K, S, Z, dtype=torch.float64, device=device)
        for _ in range(horizon):
            after = torch.einsum("kzwy,kty->ktzw", eta, V)  # Σ_z′ η(z′|z, o)·V(s′, z′)
            seen = torch.einsum("atw,ktzw->katz", O, after)
            V = reward + model.gamma * torch.einsum("kza,sat,katz->ksz", pi, T, seen)
    else:
        move = torch.einsum("atw,kzwy->katzy", O, eta)  # [K, A, S′, Z, Z′]
        P = torch.einsum("kza,sat,katzy->kszty", pi, T, move)  # [K, S, Z, S′, Z′]
        A = torch.eye(S * Z, dtype=torch.float64, device=device) - model.gamma * P.reshape(K, S * Z, S * Z)
        V = torch.linalg.solve(A, reward.reshape(K, S * Z, 1)).view(K, S, Z)
    return (b0.view(1, S) * V[:, :, z0]).sum(-1)


def derived_seed(seed: int, salt: int) -> int:
    """A seed for the rollouts of run ``seed`` at ``salt`` (distinct for distinct pairs while salt < 10⁶)."""
    return int(seed) * 1_000_003 + int(salt) + 1


class RolloutEvaluator:
    """Monte Carlo values of K controllers per seed, M rollouts each, in one batch of ``env_cfg`` (module
    docstring); ``seeds`` [S] are the runs whose controllers are evaluated together (seed-batched search)."""

    def __init__(self, env_cfg, controllers: int, rollouts: int, seeds: list[int], gamma: float, device="cpu"):
        self.K, self.M, self.seeds, self.gamma = controllers, rollouts, list(seeds), gamma
        S = len(self.seeds)
        self.env = make_env(env_cfg, num_envs=S * controllers * rollouts, device=device,
                            seed=self.seeds if S > 1 else self.seeds[0])
        self.policy_of = torch.arange(S * controllers, device=self.env.device).repeat_interleave(rollouts)

    def __call__(self, fsc: FSCBatch | StochasticFSC, salt: int) -> tuple[torch.Tensor, torch.Tensor]:
        """Mean value and standard error [S, K] of ``fsc`` ([S, K, ...] deterministic, or S·K stochastic)."""
        S = len(self.seeds)
        if fsc.count != S * self.K:
            raise ValueError(f"{fsc.count} controllers for an evaluator of {S} × {self.K}")
        seeds = [derived_seed(s, salt) for s in self.seeds]
        if isinstance(fsc, StochasticFSC):  # each run's controller draws from a stream of its own seed
            gens = [torch.Generator(device=self.env.device).manual_seed(s + 7_777_777) for s in seeds]
            policy = StochasticFSCPolicy(fsc, self.policy_of, gens)
        else:
            policy = FSCPolicy(fsc, self.policy_of)
        seed = seeds if S > 1 else seeds[0]
        if isinstance(self.env, BatchedDecPOMDP):
            returns = discounted_returns(policy.act, self.env, self.gamma, seed)
        else:  # TorchRL's own batched environments: the general path
            def act(td):
                td.set((GROUP, "action"), policy.act(td.get((GROUP, "observation_index")), td.get("is_init")))
                return td

            returns = evaluate(act, self.env, self.gamma, seed).discounted_return
        returns = returns.double().view(S, self.K, self.M)
        spread = returns.std(-1) if self.M > 1 else torch.zeros_like(returns[..., 0])
        return returns.mean(-1), spread / math.sqrt(self.M)

    def close(self) -> None:
        self.env.close()
