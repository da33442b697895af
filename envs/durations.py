"""Random macro-action durations of the asynchronous Dec-POSMDP domains (docs/SPEC.md §2.10, §2.11): a macro-action
of mean m lasts 1 + Binomial(k, (m − 1)/k) primitive steps, k = ⌈2(m − 1)⌉ (mean m, between 1 and 1 + k), drawn from
one uniform by inverting the binomial's CDF; ``fixed`` makes it last round(m) steps."""

from __future__ import annotations

import torch


class Durations:
    """Durations of A macro-actions with means ``means`` [A] (≥ 1 steps each)."""

    def __init__(self, means: torch.Tensor, fixed: bool, device):
        means = means.to(torch.float64)
        if fixed:
            self.base = (means + 0.5).floor().long().clamp(min=1).to(device)
            self.cdf = torch.ones(len(means), 0, device=device)
            return
        self.base = torch.ones(len(means), dtype=torch.long, device=device)
        trials = torch.ceil(2 * (means - 1) - 1e-9).clamp(min=0).long()
        p = (means - 1) / trials.clamp(min=1)
        j = torch.arange(int(trials.max()), dtype=torch.float64)
        pmf = [torch.distributions.Binomial(int(k), float(q)).log_prob(j.clamp(max=int(k))).exp()
               if k else torch.zeros_like(j) for k, q in zip(trials, p, strict=True)]
        cdf = torch.stack(pmf).cumsum(-1)
        cdf[trials.unsqueeze(-1) <= j] = 1.0  # X ≤ k surely (no rounding past the last trial)
        self.cdf = cdf.float().to(device)

    def draw(self, kind: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
        """Steps [...] of macro-actions ``kind`` [...] (indices into the means) from uniforms ``u`` [...]."""
        steps = self.base[kind]
        if self.cdf.shape[1]:
            steps = steps + (u.unsqueeze(-1) >= self.cdf[kind]).sum(-1)
        return steps
