"""Policy-distillation losses (Rusu et al. 2015, "Policy Distillation"; docs/SPEC.md §3.3).

For teacher Q-values q_T and student Q-values q_S [..., |A|] at one step of one agent:

* ``kl``:  Σ_a p_T(a) (log p_T(a) − log p_S(a)), with p_T = softmax(q_T / T) (the teacher sharpened by a low
  temperature T) and p_S = softmax(q_S) (the student at temperature 1);
* ``nll``: −log p_S(argmax_a q_T) (the teacher's greedy action as a label);
* ``mse``: mean_a (q_T(a) − q_S(a))² (regression on the Q-values).

Actions an agent does not have (``valid`` False) take no part. :func:`distillation_loss` averages a loss over the
valid steps of each row (agent network) and returns it per row, so that seed-batched sessions, whose agents are
disjoint rows, get exactly the gradients of their own runs.
"""

from __future__ import annotations

import torch

LOSSES = ("kl", "nll", "mse")


def step_losses(q_student: torch.Tensor, q_teacher: torch.Tensor, kind: str, temperature: float,
                valid: torch.Tensor | None = None) -> torch.Tensor:
    """The loss at every step, [...]: inputs [..., |A|]; ``valid`` broadcasts against them."""
    if kind not in LOSSES:
        raise ValueError(f"unknown distillation loss {kind!r} (choose from {', '.join(LOSSES)})")
    if temperature <= 0:
        raise ValueError(f"the temperature must be > 0 (got {temperature})")
    if valid is not None:
        valid = valid.expand_as(q_student)
    if kind == "mse":
        err = (q_teacher - q_student).square()
        if valid is None:
            return err.mean(-1)
        return (err * valid).sum(-1) / valid.sum(-1).clamp(min=1)
    neg_inf = torch.finfo(q_student.dtype).min
    log_p_student = (q_student if valid is None else q_student.masked_fill(~valid, neg_inf)).log_softmax(-1)
    teacher = q_teacher if valid is None else q_teacher.masked_fill(~valid, neg_inf)
    if kind == "nll":
        return -log_p_student.gather(-1, teacher.argmax(-1, keepdim=True)).squeeze(-1)
    log_p_teacher = (teacher / temperature).log_softmax(-1)
    terms = log_p_teacher.exp() * (log_p_teacher - log_p_student)
    return (terms if valid is None else terms.masked_fill(~valid, 0.0)).sum(-1)


def distillation_loss(q_student: torch.Tensor, q_teacher: torch.Tensor, mask: torch.Tensor, kind: str = "kl",
                      temperature: float = 0.01, valid: torch.Tensor | None = None) -> torch.Tensor:
    """[R]: the mean loss over the steps where ``mask`` [batch, τ, R] is 1, per row R (q's [batch, τ, R, |A|])."""
    per_step = step_losses(q_student, q_teacher, kind, temperature, valid)
    return (per_step * mask).sum((0, 1)) / mask.sum((0, 1)).clamp(min=1)
