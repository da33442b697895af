"""The HBNI filters (docs/SPEC.md §3.9): fitted on labelled streams by the sampler of ``envs.perception.hbni``,
then filtering new objects with the posterior predictive.

* ``HBNIFilter``: p(z = m | y₁:ₜ, D) ∝ π_m (1/S) Σ_s ∏ₜ Dir(yₜ; θ_m⁽ˢ⁾) over the S posterior draws θ⁽ˢ⁾ — the
  object's own frames also weigh the draws, as the exact posterior predictive does.
* ``OnlineHBNIFilter``: each object has its own noise scale ρ (its lighting: yₜ | z = m ~ Dir(ρ·θ_m)), log ρ ~
  N(0, σ²) (σ = ``object_spread``), integrated by Gauss–Hermite quadrature over G nodes; while filtering, the
  object's frames adapt its ρ (``noise_scale()``: the posterior mean of ρ per object). DecTL's online variant.

A fitted model is a plain dict of tensors (``model_state``), written to ``model.pt`` by ``algo=hbni_filtering`` and
read back by ``load_model`` (the quadrotor's HBNI detector uses one).
"""

from __future__ import annotations

import math
from pathlib import Path

import torch

from dectl.schema import ConfigError
from envs.perception.dirichlet import LabelledStats
from envs.perception.filters import MixtureDirichlet, quadrature
from envs.perception.hbni import HBNIPrior, Posterior, SamplerConfig, sample_posterior
from envs.perception.streams import check_outputs

MODEL_FORMAT = "dectl-hbni/1"


class HBNIFilter(MixtureDirichlet):
    """The posterior predictive of the fitted HBNI model (module docstring)."""

    name = "hbni"

    def __init__(self, classes: int, prior=None, hbni: HBNIPrior | None = None, sampler: SamplerConfig | None = None,
                 generator: torch.Generator | None = None, check: bool = True):
        self.hbni, self.sampler = hbni or HBNIPrior(), sampler or SamplerConfig()
        self.generator = generator or torch.Generator().manual_seed(0)
        self.fitted: Posterior | None = None
        super().__init__(torch.ones(classes, classes, dtype=torch.float64), prior=prior, check=check)

    def fit(self, outputs: torch.Tensor, labels: torch.Tensor, progress=None) -> HBNIFilter:
        check_outputs(outputs, self.classes, "labelled outputs")
        stats = LabelledStats.of(outputs, labels, self.classes)
        self.fitted = sample_posterior(stats, self.hbni, self.sampler, self.generator, progress)
        return self.use(self.fitted.theta[0])

    def use(self, theta: torch.Tensor) -> HBNIFilter:
        """Filter with these posterior draws θ [S, K, K] (a fitted or a loaded model)."""
        if theta.dim() != 3 or theta.shape[1:] != (self.classes, self.classes):
            raise ConfigError(f"an HBNI model for {theta.shape[-1]} classes cannot filter {self.classes} classes.")
        self.draws = theta.to(torch.float64)
        self.set_components(self._components(self.draws), self._log_weights(self.draws.shape[0]))
        self.reset(1)
        return self

    def _components(self, draws: torch.Tensor) -> torch.Tensor:
        return draws.permute(1, 0, 2)  # [K, S, K]

    def _log_weights(self, draws: int) -> torch.Tensor:
        return torch.full((self.classes, draws), -math.log(draws), dtype=torch.float64)


class OnlineHBNIFilter(HBNIFilter):
    """HBNI with a per-object noise scale adapted while filtering (module docstring)."""

    name = "hbni_online"

    def __init__(self, classes: int, prior=None, hbni: HBNIPrior | None = None, sampler: SamplerConfig | None = None,
                 generator: torch.Generator | None = None, object_spread: float = 1.0, nodes: int = 9,
                 check: bool = True):
        self.scales, self.log_node_weights = quadrature(object_spread, nodes)
        super().__init__(classes, prior, hbni, sampler, generator, check)

    def _components(self, draws: torch.Tensor) -> torch.Tensor:
        S, K, _ = draws.shape
        scaled = draws.permute(1, 0, 2).unsqueeze(2) * self.scales.view(1, 1, -1, 1)  # [K, S, G, K]
        return scaled.reshape(K, S * len(self.scales), K)

    def _log_weights(self, draws: int) -> torch.Tensor:
        per = self.log_node_weights - math.log(draws)
        return per.repeat(draws).expand(self.classes, -1).clone()

    def noise_scale(self) -> torch.Tensor:
        """[B] the posterior mean of each object's noise scale ρ given its frames so far."""
        weights = torch.softmax(self.component_log_posterior().flatten(1), -1)  # [B, K·S·G]
        rho = self.scales.repeat(self.draws.shape[0]).repeat(self.classes)
        return weights @ rho


def model_state(fitted: Posterior, classes: int, noise: dict | None = None) -> dict:
    """The fitted model as a plain dict (``model.pt``): the posterior draws and what they were fitted on."""
    return {"format": MODEL_FORMAT, "classes": classes, **fitted.state(), "noise": noise or {}}


def load_model(path: str | Path, classes: int, name: str) -> dict:
    """A model file written by ``algo=hbni_filtering`` (ConfigError if missing, foreign, or for other classes)."""
    path = Path(path)
    hint = (f"fit one with python experiments/run.py algo=hbni_filtering env=classifier_streams env.classes={classes} "
            "(it writes <run>/model.pt)")
    if not path.is_file():
        raise ConfigError(f"{name}={path} is not a file; {hint}.")
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as err:  # noqa: BLE001 - any unreadable file gets the same sentence
        raise ConfigError(f"{name}={path} is not a readable model file ({type(err).__name__}); {hint}.") from None
    if not isinstance(state, dict) or state.get("format") != MODEL_FORMAT:
        raise ConfigError(f"{name}={path} is not an HBNI model file ({MODEL_FORMAT}); {hint}.")
    if int(state["classes"]) != classes:
        raise ConfigError(f"{name}={path} was fitted for {state['classes']} classes but {classes} are needed; "
                          f"{hint}.")
    return state
