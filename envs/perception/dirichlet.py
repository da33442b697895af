"""Dirichlet algebra the filters and the HBNI sampler share (docs/SPEC.md §3.9): log normalisers, sufficient
statistics of labelled streams and the maximum-likelihood fit (Minka's Newton iteration; DecTL writes it because
torch has none and scipy's is per vector)."""

from __future__ import annotations

from dataclasses import dataclass

import torch

from envs.perception.streams import log_outputs


def log_normaliser(theta: torch.Tensor) -> torch.Tensor:
    """[...]: log Γ(Σθ) − Σ log Γ(θ_k) of Dirichlet parameters θ [..., K]."""
    return torch.lgamma(theta.sum(-1)) - torch.lgamma(theta).sum(-1)


@dataclass
class LabelledStats:
    """Sufficient statistics of labelled frames, per problem: ``counts`` [P, K] frames of each true class and
    ``logsum`` [P, K, K] the sums of their log outputs (row m: frames whose truth is m)."""

    counts: torch.Tensor
    logsum: torch.Tensor

    @classmethod
    def of(cls, outputs: torch.Tensor, labels: torch.Tensor, classes: int) -> LabelledStats:
        """One problem's statistics from labelled streams: outputs [B, N, K], labels [B]."""
        logs = log_outputs(outputs).sum(1)  # [B, K]
        onehot = torch.nn.functional.one_hot(labels, classes).to(logs.dtype)  # [B, K]
        counts = onehot.sum(0) * outputs.shape[1]
        return cls(counts.unsqueeze(0), (onehot.T @ logs).unsqueeze(0))

    def log_likelihood(self, theta: torch.Tensor) -> torch.Tensor:
        """[P, ..., K]: each class's log likelihood of its frames under θ [P, ..., K, K] (without the Σ −log y
        term, which does not depend on θ)."""
        shape = (self.counts.shape[0],) + (1,) * (theta.dim() - 3) + self.counts.shape[1:]
        counts, logsum = self.counts.view(shape), self.logsum.view(*shape, -1)
        return counts * log_normaliser(theta) + (theta * logsum).sum(-1)


def inverse_digamma(y: torch.Tensor, steps: int = 6) -> torch.Tensor:
    """x with ψ(x) = y (Minka's starting point, then Newton)."""
    x = torch.where(y >= -2.22, torch.exp(y) + 0.5, -1 / (y - torch.digamma(torch.ones_like(y))))
    for _ in range(steps):
        x = x - (torch.digamma(x) - y) / torch.polygamma(1, x)
    return x


def dirichlet_mle(counts: torch.Tensor, logsum: torch.Tensor, iterations: int = 200, tol: float = 1e-12) -> torch.Tensor:
    """Maximum-likelihood Dirichlet parameters [..., K] of frames summarised by ``counts`` [...] (≥ 1) and ``logsum``
    [..., K]: Minka's fixed point ψ(α_k) = ψ(Σα) + mean log y_k, started at the moment-free guess and finished by
    Newton steps (the Hessian is diagonal plus rank one), each halved until α stays positive."""
    mean_log = logsum / counts.unsqueeze(-1)
    alpha = torch.ones_like(mean_log)
    for _ in range(20):  # fixed point: robust from anywhere
        alpha = inverse_digamma(torch.digamma(alpha.sum(-1, keepdim=True)) + mean_log)
    for _ in range(iterations):
        total = alpha.sum(-1, keepdim=True)
        grad = torch.digamma(total) - torch.digamma(alpha) + mean_log
        q = -torch.polygamma(1, alpha)
        z = torch.polygamma(1, total)
        b = (grad / q).sum(-1, keepdim=True) / (1 / z + (1 / q).sum(-1, keepdim=True))
        step = (grad - b) / q
        new = alpha - step
        for _ in range(30):
            bad = (new <= 0).any(-1, keepdim=True)
            if not bad.any():
                break
            step = torch.where(bad, step / 2, step)
            new = alpha - step
        alpha = new
        if grad.abs().max() < tol:
            break
    return alpha
