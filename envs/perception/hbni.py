"""Hierarchical Bayesian noise inference (HBNI): the model and its Metropolis-within-Gibbs sampler (docs/SPEC.md
§3.9). The HBNI paper's method section could not be read; this generative model is DecTL's reconstruction from
the verified sentences (per-class noise parameters θ_m, hyperparameters κ, γ shared between classes):

    κ ~ InvGamma(a_κ, b_κ)            the typical Dirichlet parameter of the true class   (shared)
    γ ~ InvGamma(a_γ, b_γ)            the typical Dirichlet parameter of a wrong class    (shared)
    θ_mm | κ ~ Gamma(λ, rate λ/κ)     class m's noise parameters: mean κ on its own class,
    θ_mk | γ ~ Gamma(λ, rate λ/γ)     mean γ on each other class, coefficient of variation 1/√λ (λ: ``pooling``)
    yₜ | z = m, θ ~ Dirichlet(θ_m)    each frame's classifier output

Labelled frames enter through their sufficient statistics (``LabelledStats``). One sweep of the sampler: each
class's log θ_m by a random-walk Metropolis step (all classes, chains and problems at once; the proposal covariance
is the inverse Fisher information of the Dirichlet plus the prior's curvature, scaled to an acceptance near 0.3,
both adapted during burn-in only and frozen afterwards), then κ and γ by exact Gibbs draws from their inverse-gamma
conditionals: κ | θ ~ InvGamma(a_κ + λK, b_κ + λ Σ_m θ_mm), γ | θ ~ InvGamma(a_γ + λK(K−1), b_γ + λ Σ_{m≠k} θ_mk).
``kappa``/``gamma`` set collapse a hyperprior to a point mass; ``pooling=inf`` makes θ = the centre (κ on the
diagonal, γ elsewhere). Plain torch: the model is small and its conditionals are closed-form or one-block MH, so it
needs no probabilistic-programming library (scipy is the tests' oracle).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import torch

from dectl.schema import ConfigError, param
from envs.perception.dirichlet import LabelledStats, dirichlet_mle

TARGET_ACCEPTANCE = 0.3
ADAPT_EVERY = 25


@dataclass
class HBNIPrior:
    """The hyperpriors and pooling of the HBNI model (module docstring; DecTL's defaults)."""

    pooling: float = param(2.0, "λ: Gamma shape of θ given κ, γ (coefficient of variation 1/√λ; larger: classes "
                                "share more)", gt=0.0)
    kappa_shape: float = param(2.0, "a_κ of κ ~ InvGamma(a_κ, b_κ)", gt=0.0)
    kappa_scale: float = param(8.0, "b_κ of κ ~ InvGamma(a_κ, b_κ)", gt=0.0)
    gamma_shape: float = param(2.0, "a_γ of γ ~ InvGamma(a_γ, b_γ)", gt=0.0)
    gamma_scale: float = param(2.0, "b_γ of γ ~ InvGamma(a_γ, b_γ)", gt=0.0)
    kappa: float | None = param(None, "a point mass for κ instead of its hyperprior", gt=0.0)
    gamma: float | None = param(None, "a point mass for γ instead of its hyperprior", gt=0.0)

    def check(self, prefix: str) -> None:
        if math.isinf(self.pooling) and (self.kappa is None or self.gamma is None):
            raise ConfigError(f"{prefix}.pooling=inf ties θ to κ and γ: give both {prefix}.kappa and {prefix}.gamma.")


@dataclass
class SamplerConfig:
    """Markov chains of the HBNI sampler."""

    chains: int = param(4, "independent chains (their spread gives R̂)", ge=1)
    burn_in: int = param(1000, "sweeps discarded while the proposals adapt", ge=0)
    draws: int = param(16, "draws kept per chain", ge=1)
    thin: int = param(10, "sweeps between kept draws", ge=1)


def centre(kappa: torch.Tensor, gamma: torch.Tensor, classes: int) -> torch.Tensor:
    """[..., K, K]: κ on the diagonal and γ elsewhere (the mean of θ given κ, γ)."""
    eye = torch.eye(classes, dtype=kappa.dtype, device=kappa.device)
    return gamma[..., None, None] + (kappa - gamma)[..., None, None] * eye


def inverse_gamma(shape: torch.Tensor, scale: torch.Tensor, generator: torch.Generator) -> torch.Tensor:
    return scale / torch._standard_gamma(shape, generator=generator)


@dataclass
class Posterior:
    """Draws of the HBNI posterior per problem: θ [P, S, K, K], κ [P, S], γ [P, S] (S = chains × draws), the
    chains' κ and γ at every sweep [P, chains, sweeps], the θ steps' acceptance [P, K] after burn-in, and R̂."""

    theta: torch.Tensor
    kappa: torch.Tensor
    gamma: torch.Tensor
    kappa_trace: torch.Tensor
    gamma_trace: torch.Tensor
    acceptance: torch.Tensor
    rhat: dict[str, float] = field(default_factory=dict)

    def state(self, problem: int = 0) -> dict:
        """One problem's draws as plain tensors (a model file's content)."""
        return {"theta": self.theta[problem], "kappa": self.kappa[problem], "gamma": self.gamma[problem]}


def split_rhat(draws: torch.Tensor) -> torch.Tensor:
    """Split-R̂ [P, ...] of draws [P, chains, D, ...] (Gelman et al.): ≈ 1 when the chains agree."""
    half = draws.shape[2] // 2
    if half < 2:
        return torch.full(draws.shape[:1] + draws.shape[3:], math.nan, dtype=draws.dtype)
    parts = torch.cat([draws[:, :, :half], draws[:, :, half:2 * half]], 1)  # [P, 2C, half, ...]
    within = parts.var(2).mean(1)
    between = half * parts.mean(2).var(1)
    pooled = (half - 1) / half * within + between / half
    return torch.sqrt(pooled / within.clamp(min=1e-300))


class Sampler:
    """Metropolis-within-Gibbs over (θ, κ, γ) for P problems × C chains at once (module docstring)."""

    def __init__(self, stats: LabelledStats, prior: HBNIPrior, chains: int, generator: torch.Generator):
        self.stats, self.prior, self.g = stats, prior, generator
        P, K = stats.counts.shape
        self.P, self.K, self.C = P, K, chains
        dt = torch.float64
        lam = prior.pooling
        self.kappa = torch.full((P, chains), prior.kappa if prior.kappa is not None else
                                _prior_mean(prior.kappa_shape, prior.kappa_scale), dtype=dt)
        self.gamma = torch.full((P, chains), prior.gamma if prior.gamma is not None else
                                _prior_mean(prior.gamma_shape, prior.gamma_scale), dtype=dt)
        self.fixed_theta = math.isinf(lam)
        start = centre(self.kappa, self.gamma, K)
        enough = (stats.counts >= K + 1).unsqueeze(-1)  # [P, K, 1]: a maximum-likelihood start is defined
        if not self.fixed_theta and enough.any():
            mle = dirichlet_mle(stats.counts.clamp(min=1), stats.logsum).clamp(1e-3, 1e4)
            start = torch.where(enough.unsqueeze(1), mle.unsqueeze(1), start)
        jitter = 0.0 if self.fixed_theta or chains == 1 else 0.3
        self.u = start.log() + jitter * torch.randn(P, chains, K, K, generator=generator, dtype=dt)
        self.scale = torch.ones(P, K, dtype=dt)
        self.accepted = torch.zeros(P, K, dtype=dt)
        self.proposed = 0
        self._proposal()

    # ------------------------------------------------------------------ the conditionals
    def rates(self) -> torch.Tensor:
        """[P, C, K, K] the Gamma rates λ / centre of θ given κ, γ."""
        return self.prior.pooling / centre(self.kappa, self.gamma, self.K)

    def log_target(self, u: torch.Tensor) -> torch.Tensor:
        """[P, C, K] log p(θ_m | κ, γ, data) + log-Jacobian, in u = log θ, up to a constant per class."""
        theta = u.exp()
        lam = self.prior.pooling
        return self.stats.log_likelihood(theta) + (lam * u - self.rates() * theta).sum(-1)

    def _proposal(self) -> None:
        """Cholesky factors [P, K, K, K] of each class's proposal covariance at the chains' mean point."""
        theta = self.u.exp().mean(1)  # [P, K, K]
        n = self.stats.counts.unsqueeze(-1).unsqueeze(-1)  # [P, K, 1, 1]
        fisher = torch.diag_embed(torch.polygamma(1, theta)) - torch.polygamma(1, theta.sum(-1))[..., None, None]
        outer = theta.unsqueeze(-1) * theta.unsqueeze(-2)
        rates = self.rates().mean(1)
        info = n * fisher * outer + torch.diag_embed(rates * theta)
        cov = torch.linalg.inv(info) * (2.38**2 / self.K) * self.scale[..., None, None]
        cov = 0.5 * (cov + cov.transpose(-1, -2)) + 1e-12 * torch.eye(self.K, dtype=cov.dtype)
        self.chol = torch.linalg.cholesky(cov)

    def step_theta(self) -> None:
        eps = torch.randn(self.P, self.C, self.K, self.K, 1, generator=self.g, dtype=self.u.dtype)
        proposal = self.u + (self.chol.unsqueeze(1) @ eps).squeeze(-1)
        log_ratio = self.log_target(proposal) - self.log_target(self.u)
        uniform = torch.rand(self.P, self.C, self.K, generator=self.g, dtype=self.u.dtype)
        accept = uniform.log() < log_ratio
        self.u = torch.where(accept.unsqueeze(-1), proposal, self.u)
        self.accepted += accept.to(self.u.dtype).mean(1)
        self.proposed += 1

    def step_hyper(self) -> None:
        theta, prior, K = self.u.exp(), self.prior, self.K
        lam = prior.pooling
        eye = torch.eye(K, dtype=torch.bool)
        if prior.kappa is None:
            diagonal = theta.diagonal(dim1=-2, dim2=-1).sum(-1)
            self.kappa = inverse_gamma(torch.full_like(diagonal, prior.kappa_shape + lam * K),
                                       prior.kappa_scale + lam * diagonal, self.g)
        if prior.gamma is None:
            off = theta.masked_fill(eye, 0).sum((-1, -2))
            self.gamma = inverse_gamma(torch.full_like(off, prior.gamma_shape + lam * K * (K - 1)),
                                       prior.gamma_scale + lam * off, self.g)

    def sweep(self) -> None:
        if self.fixed_theta:
            self.u = centre(self.kappa, self.gamma, self.K).log()
            return
        self.step_theta()
        self.step_hyper()

    def adapt(self) -> None:
        """Move each class's proposal scale towards the target acceptance and re-centre the proposal (burn-in)."""
        rate = self.accepted / max(self.proposed, 1)
        self.scale = self.scale * torch.exp(2.0 * (rate - TARGET_ACCEPTANCE))
        self.accepted.zero_()
        self.proposed = 0
        self._proposal()


def _prior_mean(shape: float, scale: float) -> float:
    return scale / (shape - 1) if shape > 1 else scale / shape


def sample_posterior(stats: LabelledStats, prior: HBNIPrior, sampler: SamplerConfig,
                     generator: torch.Generator, progress=None) -> Posterior:
    """Draws of (θ, κ, γ) given labelled statistics of P problems (module docstring). ``progress(k)``, if given,
    is called after each sweep."""
    chain = Sampler(stats, prior, sampler.chains, generator)
    sweeps = sampler.burn_in + sampler.draws * sampler.thin
    kept: dict[str, list[torch.Tensor]] = {"theta": [], "kappa": [], "gamma": []}
    kappa_trace, gamma_trace = [], []
    for k in range(1, sweeps + 1):
        chain.sweep()
        kappa_trace.append(chain.kappa)
        gamma_trace.append(chain.gamma)
        if k <= sampler.burn_in and k % ADAPT_EVERY == 0 and not chain.fixed_theta:
            chain.adapt()
        if k == sampler.burn_in:
            chain.accepted.zero_()
            chain.proposed = 0
        if k > sampler.burn_in and (k - sampler.burn_in) % sampler.thin == 0:
            kept["theta"].append(chain.u.exp())
            kept["kappa"].append(chain.kappa)
            kept["gamma"].append(chain.gamma)
        if progress is not None:
            progress(k)
    theta = torch.stack(kept["theta"], 2)  # [P, C, D, K, K]
    kappa, gamma = torch.stack(kept["kappa"], 2), torch.stack(kept["gamma"], 2)  # [P, C, D]
    P, C, D = kappa.shape
    rhat = {}
    if C > 1 and not chain.fixed_theta:
        rhat = {"theta": float(split_rhat(theta.log()).nan_to_num(1.0).max())}
        for name, draws in (("kappa", kappa), ("gamma", gamma)):
            if getattr(prior, name) is None:
                rhat[name] = float(split_rhat(draws.log()).nan_to_num(1.0).max())
    acceptance = chain.accepted / max(chain.proposed, 1)
    return Posterior(theta.reshape(P, C * D, *theta.shape[3:]), kappa.reshape(P, C * D), gamma.reshape(P, C * D),
                     torch.stack(kappa_trace, 2), torch.stack(gamma_trace, 2), acceptance, rhat)
