"""Sequential classification filters: a stream of classifier outputs → a posterior over the object's class
(docs/SPEC.md §3.9). Every filter is batched over objects and has one interface:

* ``fit(outputs [B, N, K], labels [B])`` learns from labelled streams (a noise-agnostic filter learns nothing);
* ``reset(objects)`` starts B new objects; ``update(y [B, K])`` takes one frame of each and returns the posterior
  [B, K]; ``posterior`` is the current one; ``run(outputs)`` resets and returns the posterior after every frame
  [B, N, K].

Frames are checked (``envs.perception.streams.check_outputs``: NaN, negative, not summing to 1, the wrong class
count: a ConfigError). The filters:

* ``ClassPrior`` — the class prior π, whatever is seen (the trivial control);
* ``MajorityVote`` — the share of frames whose largest output is each class;
* ``SSBF`` — the simple sequential Bayes filter, p(z | y₁:ₜ) ∝ π_z ∏ₜ yₜ[z]: each output read as a likelihood;
* ``MixtureDirichlet`` — frames independent given the class and a latent noise component c fixed per object:
  p(z = m | y₁:ₜ) ∝ π_m Σ_c w_mc ∏ₜ Dir(yₜ; θ_mc). One component: ``DirichletFilter``, the exact posterior for known θ;
  ``DirichletMLE`` fits that θ by maximum likelihood on labelled streams (no hierarchy); ``known_noise`` is the
  exact posterior of a known noise model whose objects each scale θ by their own ρ (the oracle). The HBNI filters of
  ``envs.perception.hbni`` are mixtures over posterior samples (and per-object noise scales).
"""

from __future__ import annotations

import numpy as np
import torch

from dectl.schema import ConfigError
from envs.perception.dirichlet import LabelledStats, dirichlet_mle, log_normaliser
from envs.perception.streams import check_outputs, log_outputs


def uniform_prior(classes: int) -> torch.Tensor:
    return torch.full((classes,), 1 / classes, dtype=torch.float64)


class ClassFilter:
    """The common interface (module docstring); subclasses keep a log score [B, K] and may override the hooks."""

    name = "filter"

    def __init__(self, classes: int, prior: torch.Tensor | None = None, check: bool = True):
        self.classes = classes
        self.log_prior = (uniform_prior(classes) if prior is None else prior.to(torch.float64)).log()
        self.check = check
        self.frames = 0
        self.reset(1)

    def fit(self, outputs: torch.Tensor, labels: torch.Tensor) -> ClassFilter:
        return self

    def reset(self, objects: int) -> None:
        self.score = self.log_prior.expand(objects, -1).clone()
        self.frames = 0

    def update(self, y: torch.Tensor) -> torch.Tensor:
        if self.check:
            check_outputs(y, self.classes)
        self._absorb(y)
        self.frames += 1
        return self.posterior

    def _absorb(self, y: torch.Tensor) -> None:
        """Fold one frame [B, K] into the state."""

    @property
    def posterior(self) -> torch.Tensor:
        return torch.softmax(self.score, -1)

    def run(self, outputs: torch.Tensor) -> torch.Tensor:
        """[B, N, K] the posterior after each frame of ``outputs`` [B, N, K] (the whole stream checked once)."""
        if self.check:
            check_outputs(outputs, self.classes)
        check, self.check = self.check, False
        try:
            self.reset(outputs.shape[0])
            return torch.stack([self.update(outputs[:, t]) for t in range(outputs.shape[1])], 1)
        finally:
            self.check = check


class ClassPrior(ClassFilter):
    name = "prior"


class MajorityVote(ClassFilter):
    name = "majority"

    def reset(self, objects: int) -> None:
        super().reset(objects)
        self.votes = torch.zeros(objects, self.classes, dtype=torch.float64, device=self.score.device)

    def _absorb(self, y: torch.Tensor) -> None:
        self.votes += torch.nn.functional.one_hot(y.argmax(-1), self.classes)

    @property
    def posterior(self) -> torch.Tensor:
        if self.frames == 0:
            return self.log_prior.exp().expand_as(self.votes)
        return self.votes / self.frames


class SSBF(ClassFilter):
    name = "ssbf"

    def _absorb(self, y: torch.Tensor) -> None:
        self.score = self.score + log_outputs(y)


class MixtureDirichlet(ClassFilter):
    """p(z = m | y₁:ₜ) ∝ π_m Σ_c w_mc ∏ₜ Dir(yₜ; θ_mc) with components θ [K, C, K] and weights ``log_weights``
    [K, C] (each class's summing to 1). Per frame: one [B, K] × [K, K·C] product; the Σ_k −log y_k term of the
    Dirichlet density is the same for every class and component, so it is left out."""

    name = "mixture"

    def __init__(self, theta: torch.Tensor, log_weights: torch.Tensor | None = None, prior=None, check: bool = True):
        self.set_components(theta, log_weights)
        super().__init__(theta.shape[0], prior, check)

    def set_components(self, theta: torch.Tensor, log_weights: torch.Tensor | None = None) -> None:
        theta = theta.to(torch.float64)
        if theta.dim() == 2:
            theta = theta.unsqueeze(1)
        K, C, _ = theta.shape
        if theta.shape[2] != K or (theta <= 0).any() or not torch.isfinite(theta).all():
            raise ConfigError(f"Dirichlet parameters must be positive and [K, C, K] (got {tuple(theta.shape)}).")
        self.theta = theta
        self.log_weights = torch.full((K, C), -torch.log(torch.tensor(float(C))).item(), dtype=torch.float64) \
            if log_weights is None else log_weights.to(torch.float64)
        self._weights_t = theta.reshape(K * C, K).T.contiguous()  # [K, K·C]
        self._constant = log_normaliser(theta).reshape(K * C)

    def reset(self, objects: int) -> None:
        super().reset(objects)
        K, C = self.log_weights.shape
        self.loglik = torch.zeros(objects, K * C, dtype=torch.float64, device=self.theta.device)

    def _absorb(self, y: torch.Tensor) -> None:
        self.loglik = self.loglik + log_outputs(y) @ self._weights_t + self._constant

    def component_log_posterior(self) -> torch.Tensor:
        """[B, K, C] log p(z = m, c | y₁:ₜ) up to a constant per object."""
        K, C = self.log_weights.shape
        return self.log_prior.view(1, K, 1) + self.log_weights + self.loglik.view(-1, K, C)

    @property
    def posterior(self) -> torch.Tensor:
        return torch.softmax(torch.logsumexp(self.component_log_posterior(), -1), -1)


class DirichletFilter(MixtureDirichlet):
    """Known θ [K, K]: the exact posterior π_m ∏ₜ Dir(yₜ; θ_m) / Σ (the oracle when θ is the truth)."""

    name = "dirichlet"


class DirichletMLE(MixtureDirichlet):
    """θ fitted by maximum likelihood per class on labelled streams (no hierarchy; the flat control)."""

    name = "dirichlet_mle"

    def __init__(self, classes: int, prior=None, check: bool = True):
        super().__init__(torch.ones(classes, classes, dtype=torch.float64), prior=prior, check=check)

    def fit(self, outputs: torch.Tensor, labels: torch.Tensor) -> DirichletMLE:
        check_outputs(outputs, self.classes, "labelled outputs")
        stats = LabelledStats.of(outputs, labels, self.classes)
        missing = (stats.counts[0] < 2).nonzero().flatten().tolist()
        if missing:
            raise ConfigError(f"a maximum-likelihood Dirichlet needs at least 2 labelled frames of every class; "
                              f"class{'es' if len(missing) > 1 else ''} {missing} have fewer.")
        self.set_components(dirichlet_mle(stats.counts[0], stats.logsum[0]))
        self.reset(1)
        return self


def quadrature(spread: float, nodes: int) -> tuple[torch.Tensor, torch.Tensor]:
    """(ρ_g, log w_g) [G]: Gauss–Hermite nodes and weights of log ρ ~ N(0, spread²) (one node at ρ = 1 when
    spread is 0)."""
    if spread == 0:
        return torch.ones(1, dtype=torch.float64), torch.zeros(1, dtype=torch.float64)
    x, w = np.polynomial.hermite_e.hermegauss(nodes)
    return torch.tensor(np.exp(spread * x)), torch.tensor(np.log(w / w.sum()))


def known_noise(theta: torch.Tensor, spread: float = 0.0, prior=None, nodes: int = 15) -> MixtureDirichlet:
    """The exact posterior of the noise model yₜ | z = m, ρ ~ Dir(ρ·θ_m), log ρ ~ N(0, spread²) (θ [K, K] known;
    ρ integrated by Gauss–Hermite quadrature): the Bayes-optimal filter of synthetic streams."""
    scales, log_w = quadrature(spread, nodes)
    components = theta.to(torch.float64).unsqueeze(1) * scales.view(1, -1, 1)  # [K, G, K]
    return MixtureDirichlet(components, log_w.expand(theta.shape[0], -1).clone(), prior=prior)
