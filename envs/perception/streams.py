"""Streams of classifier outputs, and the check every filter applies to them (docs/SPEC.md §3.9).

A stream is [B, N, K]: B objects, N frames each, one probability vector over K classes per frame. Synthetic streams
draw each object's class from the class prior and each frame from Dirichlet(ρ_b·θ_z) (``envs.perception.noise``;
ρ_b the object's own concentration factor, 1 without ``spread``). Dirichlet draws are normalised Gamma draws from the
caller's ``torch.Generator``, so a seed fixes every stream. Recorded streams (real classifier outputs with their
labels) load from a ``.npz`` file holding ``outputs`` [B, N, K] and ``labels`` [B].
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from dectl.schema import ConfigError
from envs.perception.noise import SUM_TOLERANCE

FLOOR = 1e-12
"""Outputs are floored here before their logarithm (a float32 softmax can underflow to 0, and log 0 would make a
class impossible for good)."""


def sample_dirichlet(alpha: torch.Tensor, generator: torch.Generator) -> torch.Tensor:
    """Dirichlet draws [..., K] for parameters ``alpha`` [..., K] (float64), from ``generator``."""
    gamma = torch._standard_gamma(alpha, generator=generator)  # the sampler torch.distributions.Gamma uses
    total = gamma.sum(-1, keepdim=True)
    return torch.where(total > 0, gamma / total.clamp(min=torch.finfo(gamma.dtype).tiny),
                       torch.full_like(gamma, 1 / alpha.shape[-1]))


def object_scales(objects: int, spread: float, generator: torch.Generator, device="cpu") -> torch.Tensor:
    """[B] each object's concentration factor ρ_b = exp(spread·ε), ε ~ N(0, 1) (all 1 when spread is 0)."""
    if spread == 0:
        return torch.ones(objects, dtype=torch.float64, device=device)
    eps = torch.randn(objects, generator=generator, dtype=torch.float64, device=device)
    return torch.exp(spread * eps)


def sample_streams(theta: torch.Tensor, prior: torch.Tensor, objects: int, frames: int, generator: torch.Generator,
                   spread: float = 0.0, labels: torch.Tensor | None = None, with_scales: bool = False):
    """(outputs [B, N, K] float64, labels [B] int64): B objects drawn from ``prior`` [K] (or given ``labels``), N
    frames each from Dirichlet(ρ_b·θ[label]), θ [K, K]; ``with_scales`` adds the objects' ρ [B]."""
    if labels is None:
        labels = torch.multinomial(prior.to(theta.dtype), objects, replacement=True, generator=generator)
    scale = object_scales(objects, spread, generator, theta.device)
    alpha = (scale.view(-1, 1) * theta[labels]).unsqueeze(1).expand(-1, frames, -1)
    outputs = sample_dirichlet(alpha.contiguous(), generator)
    return (outputs, labels, scale) if with_scales else (outputs, labels)


def check_outputs(outputs: torch.Tensor, classes: int, what: str = "classifier outputs") -> None:
    """ConfigError, in one sentence, unless ``outputs`` [..., K] are probability vectors over ``classes`` classes:
    no NaN, no negative entry, each summing to 1 within SUM_TOLERANCE."""
    if outputs.dim() == 0 or outputs.shape[-1] != classes:
        got = outputs.shape[-1] if outputs.dim() else "no"
        raise ConfigError(f"{what} have {got} classes but the model has {classes}.")
    if torch.isnan(outputs).any():
        raise ConfigError(f"{what} hold NaN entries; every frame must be a probability vector.")
    if (outputs < 0).any():
        raise ConfigError(f"{what} hold negative entries (lowest {float(outputs.min()):.3g}); every frame must be a "
                          "probability vector.")
    error = (outputs.sum(-1) - 1).abs()
    if (error > SUM_TOLERANCE).any():
        raise ConfigError(f"{what} do not sum to 1 (off by up to {float(error.max()):.3g}; tolerance "
                          f"{SUM_TOLERANCE:g}): pass probabilities (a softmax), not scores.")


def log_outputs(outputs: torch.Tensor) -> torch.Tensor:
    """log of the floored outputs, float64."""
    return outputs.to(torch.float64).clamp(min=FLOOR).log()


def load_recorded(path: str | Path, classes: int, name: str = "env.recorded") -> tuple[torch.Tensor, torch.Tensor]:
    """(outputs [B, N, K] float64, labels [B] int64) of a recorded-streams file, checked (ConfigError)."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"{name}={path} is not a file (a .npz with arrays 'outputs' [B, N, K] and 'labels' [B]).")
    try:
        with np.load(path, allow_pickle=False) as data:
            outputs, labels = np.asarray(data["outputs"], dtype=np.float64), np.asarray(data["labels"])
    except (KeyError, ValueError, OSError) as err:
        raise ConfigError(f"{name}={path} is not a .npz with arrays 'outputs' and 'labels' ({err}).") from None
    if outputs.ndim != 3 or labels.shape != outputs.shape[:1] or outputs.shape[1] < 1:
        raise ConfigError(f"{name}={path}: 'outputs' must be [B, N ≥ 1, K] and 'labels' [B] (got {outputs.shape} and "
                          f"{labels.shape}).")
    outputs_t = torch.from_numpy(outputs)
    check_outputs(outputs_t, classes, f"the outputs of {name}={path}")
    if not np.issubdtype(labels.dtype, np.integer) or labels.min() < 0 or labels.max() >= classes:
        raise ConfigError(f"{name}={path}: 'labels' must be integers in 0…{classes - 1}.")
    return outputs_t, torch.from_numpy(labels.astype(np.int64))
