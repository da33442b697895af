"""The hysteretic double-DQN loss over recurrent traces (docs/SPEC.md §3.1), as a TorchRL ``LossModule``.

For each agent i and valid (unpadded) step t of a sampled trace:

    y_t = r_t + γ(1 − d_t) Q̄(h_{t+1}, argmax_a Q(h_{t+1}, a)),   δ_t = y_t − Q(h_t, a_t)
    L⁽ⁱ⁾ = Σ_t mask_t · w(δ_t) · δ_t² / Σ_t mask_t,   w = 1 if δ ≥ 0 else β

The returned ``loss`` is Σ_i L⁽ⁱ⁾: with parameters stacked per agent, agent i's gradient is exactly the gradient of
its own L⁽ⁱ⁾. β = 1 is the plain double-DQN squared loss (Dec-DRQN). Both networks run on the trace's τ + 1
observations from a zero recurrent state — or, when the batch carries a burn-in prefix (``burn_obs``,
``burn_state``, ``burn_reset``), from the stored state run through the prefix without gradient (as R2D2). The
target network is TorchRL's target-parameter copy, updated on ``torchrl.objectives.HardUpdate``'s schedule per run
(``per_run.py``'s :class:`PerRunHardUpdate`); it runs in the same call as the online network, as constant parameter rows that receive no gradient. The TD part's gradient is
written out (``backward="written"``, one autograd node); ``backward="autograd"`` computes the same loss with plain
differentiable operations (:func:`hysteretic_td`). β is a number or one value per agent row [n] (seed-batched
runs with different β); with ``runs`` K the agent rows are K runs' teams and the statistics are per run ([K],
each summed over its own rows only).
"""

from __future__ import annotations

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.objectives import LossModule

from algorithms.recurrent.per_run import run_sums


class HystereticDQNLoss(LossModule):
    """Inputs (TensorDict [batch]): ``obs`` [b, τ+1, n, d], ``action``/``reward``/``terminated``/``mask``
    [b, τ, n]. Outputs: ``loss`` (to minimise), and per run [K]: ``loss_value``, ``td_error`` (mean |δ| over
    valid steps), ``q`` (mean Q taken)."""

    value_network: torch.nn.Module
    value_network_params: TensorDictBase
    target_value_network_params: TensorDictBase

    def __init__(self, value_network: torch.nn.Module, gamma: float, beta: float = 1.0,
                 valid_actions: torch.Tensor | None = None, backward: str = "written", runs: int = 1):
        super().__init__()
        self.runs = runs
        self.td_loss = _HystereticTD.apply if backward == "written" else hysteretic_td
        self.convert_to_functional(value_network, "value_network", create_target_params=True)
        self._param_keys = {".".join(k) if isinstance(k, tuple) else k: k  # name the network takes → TensorDict key
                            for k in self.value_network_params.keys(include_nested=True, leaves_only=True)}
        self.gamma = gamma
        self.beta = beta
        self.register_buffer("valid_actions", valid_actions if valid_actions is not None else torch.ones(0))
        self._all_valid = valid_actions is None or bool(valid_actions.all())

    def _weights(self, params: TensorDictBase) -> dict[str, torch.Tensor]:
        return {name: params.get(key) for name, key in self._param_keys.items()}

    def _online_and_target_q(self, obs, burn_in: tuple[torch.Tensor, ...] | None = None):
        """Both networks in one call: the target's weights are the network's ``constant`` rows (no gradient)."""
        online, target = self._weights(self.value_network_params), self._weights(self.target_value_network_params)
        state = None
        if burn_in is not None:
            prefix, stored, reset = burn_in
            with torch.no_grad():
                _, state = self.value_network(prefix, stored.chunk(2, -1), reset, weights=online, constant=target)
        q, _ = self.value_network(obs, state, weights=online, constant=target)
        n = obs.shape[2]
        return q[:, :, :n], q[:, :, n:].detach()

    def forward(self, batch: TensorDictBase) -> TensorDictBase:
        obs, action = batch.get("obs"), batch.get("action")
        reward, terminated, mask = batch.get("reward"), batch.get("terminated"), batch.get("mask")
        burn_in = (batch.get("burn_obs"), batch.get("burn_state"), batch.get("burn_reset")) \
            if "burn_obs" in batch.keys() else None
        q, q_target = self._online_and_target_q(obs, burn_in)  # [b, τ+1, n, A]
        with torch.no_grad():
            q_next = q[:, 1:].detach()
            if not self._all_valid:
                q_next = q_next.masked_fill(~self.valid_actions, -torch.inf)
            best = q_next.argmax(-1, keepdim=True)
            target = reward + self.gamma * (~terminated).float() * q_target[:, 1:].gather(-1, best).squeeze(-1)
        loss, taken, delta = self.td_loss(q, target, action, mask, self.beta)  # taken, δ: [b, τ, n]
        K = self.runs
        with torch.no_grad():
            valid = run_sums(mask, K).clamp(min=1.0)
            per_step = torch.where(delta < 0, self.beta * delta, delta) * delta * mask / mask.sum((0, 1)).clamp(min=1.0)
            stats = {"loss_value": run_sums(per_step, K), "td_error": run_sums(delta.abs() * mask, K) / valid,
                     "q": run_sums(taken * mask, K) / valid}
        return TensorDict({"loss": loss, **stats}, batch_size=[])


def hysteretic_td(q, target, action, mask, beta):
    """Σ_i Σ_t mask · w(δ) · δ² / Σ_t mask with δ = target − Q(h_t, a_t), as plain differentiable operations;
    also the taken Q-values and δ (no gradient). ``q`` [b, τ+1, n, A]; the rest [b, τ, n]."""
    taken = q[:, :-1].gather(-1, action.unsqueeze(-1)).squeeze(-1)
    delta = target - taken
    weight = torch.where(delta < 0, torch.as_tensor(beta, dtype=delta.dtype, device=delta.device).expand_as(delta),
                         torch.ones_like(delta))
    per_agent = (weight * delta.square() * mask).sum((0, 1)) / mask.sum((0, 1)).clamp(min=1.0)
    return per_agent.sum(), taken.detach(), delta.detach()


class _HystereticTD(torch.autograd.Function):
    """Σ_i Σ_t mask · w(δ) · δ² / Σ_t mask, δ = target − Q(h_t, a_t), from the Q-values of all actions
    [b, τ+1, n, A]; its gradient −2 · w(δ) · δ / Σ_t mask lands on the taken actions (one node instead of autograd's
    chain of gather, weighting and reductions). Also returns the taken Q-values and δ (no gradient)."""

    @staticmethod
    def forward(ctx, q, target, action, mask, beta):
        index = action.unsqueeze(-1)
        taken = q[:, :-1].gather(-1, index).squeeze(-1)
        delta = target - taken
        scaled = torch.where(delta < 0, beta * delta, delta).mul_(mask).div_(mask.sum((0, 1)).clamp(min=1.0))
        ctx.save_for_backward(scaled, index)
        ctx.q_shape = q.shape
        ctx.mark_non_differentiable(taken, delta)
        return (scaled * delta).sum(), taken, delta

    @staticmethod
    def backward(ctx, g_loss, _g_taken, _g_delta):
        scaled, index = ctx.saved_tensors
        gq = scaled.new_zeros(ctx.q_shape)
        gq[:, :-1].scatter_(-1, index, scaled.unsqueeze(-1).mul(-2.0 * g_loss))
        return gq, None, None, None, None
