"""Optimisation of K independent runs whose parameters are the row blocks of one tensor (seed-batched training).

Run k owns rows ``[k·n, (k+1)·n)`` of the flat parameter [K·n, P] (its n agents' networks). Everything that is per
run in an unbatched learner is kept per run here, so that run k evolves exactly as it would alone:

* :class:`PerRunAdam` — Adam (the equations of ``torch.optim.Adam``, without weight decay or AMSGrad) with a step
  count, learning rate and on/off switch per run: a run that does not learn at this update (still warming up, or out
  of update credit) keeps its parameters and moments bit for bit;
* :func:`clip_per_run` — gradient-norm clipping over each run's rows (as ``clip_grad_norm_`` over one run's
  parameters);
* :class:`PerRunHardUpdate` — TorchRL ``HardUpdate``'s schedule (copy on the update after every ``interval``
  counted updates) kept per run;
* :class:`UpdateCredit` — ``updates_per_frame`` gradient updates per frame, owed per run or in phase.

Per-run reductions (norms, statistics) are taken over each run's own contiguous block, one call per run, so they
add up in the same order as in a job of one run. ``torch.optim.Adam`` holds one step count per tensor and cannot skip
rows, hence this small optimiser.
"""

from __future__ import annotations

from collections.abc import Iterator

import torch


def run_blocks(x: torch.Tensor, runs: int) -> list[torch.Tensor]:
    """Run k's contiguous block of ``x`` [..., K·n] (last dimension split), each [..., n] made contiguous."""
    K = runs
    if K == 1:
        return [x]
    blocks = x.reshape(-1, K, x.shape[-1] // K).transpose(0, 1).contiguous()
    return [b.view(*x.shape[:-1], -1) for b in blocks]


def run_sums(x: torch.Tensor, runs: int) -> torch.Tensor:
    """[K]: the sum of each run's block of ``x`` [..., K·n]."""
    return torch.stack([b.sum() for b in run_blocks(x, runs)])


class PerRunAdam:
    def __init__(self, param: torch.Tensor, runs: int, lr: list[float], betas=(0.9, 0.999), eps: float = 1e-8):
        self.param, self.K = param, runs
        self.rows = param.shape[0] // runs
        self.beta1, self.beta2, self.eps = betas[0], betas[1], eps
        self.lr = torch.tensor(lr, dtype=param.dtype, device=param.device)
        self.m = torch.zeros_like(param)
        self.v = torch.zeros_like(param)
        self.steps = torch.zeros(runs, dtype=torch.long)

    def _rows(self, per_run: torch.Tensor) -> torch.Tensor:
        return per_run.to(self.param.device, self.param.dtype).repeat_interleave(self.rows).unsqueeze(-1)

    @torch.no_grad()
    def step(self, active: torch.Tensor) -> None:
        """One Adam step for the runs where ``active`` [K] (bool) is set; the others are left untouched."""
        grad = self.param.grad
        active = active.cpu()
        self.steps += active.long()
        step = self.steps.clamp(min=1).double()
        on = active.double()
        bc1 = 1.0 - self.beta1 ** step
        bc2_sqrt = (1.0 - self.beta2 ** step).sqrt()
        step_size = self._rows(self.lr.double().cpu() / bc1 * on)
        w1 = self._rows((1.0 - self.beta1) * on)
        self.m.lerp_(grad, w1)
        decay = self._rows(1.0 - (1.0 - self.beta2) * on)
        self.v.mul_(decay).addcmul_(grad * self._rows((1.0 - self.beta2) * on), grad)
        denom = (self.v.sqrt() / self._rows(bc2_sqrt)).add_(self.eps)
        self.param.sub_(self.m / denom * step_size)

    def state_dict(self) -> dict:
        return {"m": self.m, "v": self.v, "steps": self.steps, "lr": self.lr}

    def load_state_dict(self, state: dict) -> None:
        self.m.copy_(state["m"])
        self.v.copy_(state["v"])
        self.steps.copy_(state["steps"])
        self.lr.copy_(state["lr"])


@torch.no_grad()
def clip_per_run(grad: torch.Tensor, runs: int, max_norm: float) -> None:
    """Scale each run's rows of ``grad`` [K·n, P] so that their norm is at most ``max_norm`` (in place)."""
    rows = grad.shape[0] // runs
    norms = torch.stack([torch.linalg.vector_norm(grad[k * rows : (k + 1) * rows]) for k in range(runs)])
    coef = (max_norm / (norms + 1e-6)).clamp(max=1.0)
    grad.mul_(coef.repeat_interleave(rows).unsqueeze(-1))


class PerRunHardUpdate:
    """Copy a run's online rows into its target rows on the update after every ``interval`` counted updates (the
    schedule of ``torchrl.objectives.HardUpdate``), per run."""

    def __init__(self, online: torch.Tensor, target: torch.Tensor, runs: int, interval: int):
        self.online, self.target, self.K, self.interval = online, target, runs, interval
        self.rows = online.shape[0] // runs
        self.counter = [0] * runs

    @torch.no_grad()
    def step(self, active: list[bool]) -> None:
        for k, on in enumerate(active):
            if not on:
                continue
            if self.counter[k] == self.interval:
                rows = slice(k * self.rows, (k + 1) * self.rows)
                self.target[rows].copy_(self.online[rows])
                self.counter[k] = 0
            else:
                self.counter[k] += 1


class UpdateCredit:
    """Gradient updates owed at a rate per frame (``updates_per_frame``), and which runs take each of them.

    * ``per_run`` (seed batching): each run earns credit only once it is ready (warmed up) and spends it on its own,
      so it updates on exactly the frames where it would update alone; an update serves the runs that owe one;
    * in phase (``per_run`` False: independent sessions of one team, distillation's students): one credit for all,
      spent on one batched update of every run that is ready, so that K runs cost one update per step, not one per
      run whose warm-up ended on another step.
    """

    def __init__(self, runs: int, per_run: bool):
        self.runs, self.per_run = runs, per_run
        self.credit: list[float] | float = [0.0] * runs if per_run else 0.0

    def updates(self, frames: int, rates: list[float], ready: list[bool]) -> Iterator[list[bool]]:
        """Earn ``frames`` × each run's rate (in phase: run 0's), then yield the runs each owed update serves."""
        if not self.per_run:
            self.credit += frames * rates[0]
            while self.credit >= 1.0:
                self.credit -= 1.0
                if any(ready):
                    yield list(ready)
            return
        self.credit = [c + frames * r if on else c for c, r, on in zip(self.credit, rates, ready, strict=True)]
        while True:
            active = [c >= 1.0 for c in self.credit]
            if not any(active):
                return
            self.credit = [c - 1.0 if on else c for c, on in zip(self.credit, active, strict=True)]
            yield active

    def state_dict(self) -> list[float] | float:
        return list(self.credit) if self.per_run else self.credit

    def load_state_dict(self, state: list[float] | float) -> None:
        self.credit = [float(c) for c in state] if self.per_run else float(state)
