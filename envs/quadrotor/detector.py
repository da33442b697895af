"""Macro-observations of the ground target: which lattice cell a vehicle's detector reports (docs/SPEC.md §2.7,
§3.9).

A detector maps the true target cell seen by each vehicle to a reported cell or "missed" (the value ``cells``). The
environment only calls :meth:`Detector.observe`. ``env.detector`` picks one:

* ``noisy`` — :class:`NoisyDetector`: a miss, a uniformly drawn wrong cell, or the true cell, at fixed rates;
* ``ssbf``, ``hbni`` — :class:`FrameDetector`: per survey, a miss with probability ``flicker``, else a classifier
  looks at ``frames`` frames of the target's cell (K = cells classes, Dirichlet output noise θ of
  ``envs.perception.noise``) and a classification filter of ``envs.perception`` turns them into the reported cell
  (its posterior's most probable class). The HBNI filter is fitted on labelled surveys (or read from a model file).

Every detector has a likelihood table P(report | truth) [cells, cells + 1] (last column: missed): the macro-
observation model a planner samples from. A frame detector estimates it by simulation — from the true noise, or from
its own fitted model's posterior predictive (what HBNI has learned); the training run's report compares the two.
"""

from __future__ import annotations

from typing import Protocol

import torch

from envs.perception.filters import ClassFilter
from envs.perception.streams import sample_dirichlet

DETECTORS = ("noisy", "ssbf", "hbni")


class Detector(Protocol):
    cells: int

    def observe(self, true_cells: torch.Tensor, rand, generator: torch.Generator | None = None) -> torch.Tensor:
        """Reported cells [k, n] (int64; ``cells`` = missed) for the true target cells [k, n]; ``rand(*shape)``
        draws uniforms from the environment's generator, ``generator`` is that generator (for other draws)."""

    def likelihood(self, surveys: int, generator: torch.Generator) -> torch.Tensor:
        """[cells, cells + 1] P(report | truth) (float64; each row sums to 1)."""


class NoisyDetector:
    """Misses the target with probability ``flicker``; otherwise reports a uniformly drawn wrong cell with
    probability ``confusion`` and the true cell else."""

    name = "noisy"

    def __init__(self, cells: int, flicker: float, confusion: float):
        self.cells, self.flicker, self.confusion = cells, flicker, confusion

    def observe(self, true_cells: torch.Tensor, rand, generator: torch.Generator | None = None) -> torch.Tensor:
        u = rand(3, *true_cells.shape)
        wrong = (true_cells + 1 + (u[2] * (self.cells - 1)).long().clamp(max=self.cells - 2)) % self.cells
        reported = torch.where(u[1] < self.confusion, wrong, true_cells)
        return reported.masked_fill(u[0] < self.flicker, self.cells)

    def likelihood(self, surveys: int = 0, generator: torch.Generator | None = None) -> torch.Tensor:
        """The exact table (no simulation needed)."""
        C, seen = self.cells, 1 - self.flicker
        eye = torch.eye(C, dtype=torch.float64)
        table = seen * ((1 - self.confusion) * eye + self.confusion * (1 - eye) / (C - 1))
        return torch.cat([table, torch.full((C, 1), self.flicker, dtype=torch.float64)], 1)


class FrameDetector:
    """Simulated classifier frames of the target's cell filtered into the reported cell (module docstring).
    ``theta`` [cells, cells]: the classifier's true Dirichlet noise; ``classifier``: a filter over ``cells``
    classes; ``model`` [S, cells, cells]: the posterior draws the filter learned (None: it learned no noise model),
    ``fit`` a sentence on how they were obtained."""

    def __init__(self, name: str, theta: torch.Tensor, classifier: ClassFilter, frames: int, flicker: float,
                 model: torch.Tensor | None = None, fit: str = ""):
        self.name, self.theta, self.classifier = name, theta.to(torch.float64), classifier
        self.cells, self.frames, self.flicker, self.model = theta.shape[0], frames, flicker, model
        self.fit = fit  # where the model comes from, for the run's report

    def surveys(self, truth: torch.Tensor, generator: torch.Generator, theta: torch.Tensor | None = None) -> torch.Tensor:
        """[k, frames, cells] classifier outputs of ``frames`` frames of each true cell ``truth`` [k]; θ [cells,
        cells], or posterior draws [S, cells, cells] (each survey its own uniformly drawn θ⁽ˢ⁾), default the truth."""
        theta = (self.theta if theta is None else theta).to(generator.device)
        truth = truth.to(generator.device)
        if theta.dim() == 3:
            pick = torch.randint(0, theta.shape[0], truth.shape, generator=generator, device=generator.device)
            alpha = theta[pick, truth]
        else:
            alpha = theta[truth]
        return sample_dirichlet(alpha.unsqueeze(1).expand(-1, self.frames, -1).contiguous(), generator)

    def classify(self, outputs: torch.Tensor) -> torch.Tensor:
        """[k] the filter's most probable cell after all frames of each survey [k, frames, cells]."""
        return self.classifier.run(outputs.cpu())[:, -1].argmax(-1)

    def observe(self, true_cells: torch.Tensor, rand, generator: torch.Generator | None = None) -> torch.Tensor:
        missed = rand(*true_cells.shape) < self.flicker
        seen = self.classify(self.surveys(true_cells.reshape(-1), generator)).to(true_cells.device)
        return seen.view_as(true_cells).masked_fill(missed, self.cells)

    def likelihood(self, surveys: int, generator: torch.Generator, learned: bool = False) -> torch.Tensor:
        """[cells, cells + 1] P(report | truth) from ``surveys`` simulated surveys per cell: frames of the true
        noise, or (``learned``) of the fitted model's posterior predictive; the miss rate is ``flicker`` exactly."""
        if learned and self.model is None:
            raise ValueError(f"the {self.name} detector learns no noise model")
        C = self.cells
        truth = torch.arange(C).repeat_interleave(surveys)
        reported = self.classify(self.surveys(truth, generator, self.model if learned else None))
        counts = torch.zeros(C, C, dtype=torch.float64).index_put_((truth, reported), torch.ones(len(truth),
                                                                   dtype=torch.float64), accumulate=True)
        table = (1 - self.flicker) * counts / surveys
        return torch.cat([table, torch.full((C, 1), self.flicker, dtype=torch.float64)], 1)


def likelihood_report(detector, surveys: int, generator: torch.Generator) -> dict[str, str]:
    """The detector's likelihood tables as a run's files: ``detector_likelihood.csv`` (rows truth, report, true
    probability and, where the detector learned a noise model, the learned one) and a ``report.md`` section."""
    true = detector.likelihood(surveys, generator)
    learned = detector.likelihood(surveys, generator, learned=True) if getattr(detector, "model", None) is not None \
        else None
    C = detector.cells
    header = "truth,report,p_true" + (",p_learned" if learned is not None else "")
    rows = [header]
    for z in range(C):
        for r in range(C + 1):
            rows.append(f"{z},{'missed' if r == C else r},{float(true[z, r]):.6f}"
                        + (f",{float(learned[z, r]):.6f}" if learned is not None else ""))
    seen = 1 - true[:, C]
    right = true.diagonal() / seen.clamp(min=1e-12)
    following = true[torch.arange(C), (torch.arange(C) + 1) % C] / seen.clamp(min=1e-12)
    lines = [f"## The {detector.name} detector's macro-observation likelihood", "",
             f"P(report | truth) over {C} cells and a miss, "
             + (f"estimated from {surveys} simulated surveys per cell" if detector.name != "noisy" else "exact")
             + f" (full tables: detector_likelihood.csv). Given a sighting, the report is the true cell with "
             f"probability {float(right.mean()):.3f} and the next cell (m + 1, where a systematic classifier's "
             f"outputs point) with {float(following.mean()):.3f}, averaged over cells; missed "
             f"{float(true[:, C].mean()):.3f}."]
    if learned is not None:
        gap = (learned - true).abs()
        lines += ["", f"The likelihood HBNI learned (its posterior predictive, simulated the same way; the model "
                      f"{detector.fit}) against the true one: largest entry difference {float(gap.max()):.4f}, mean "
                      f"total-variation distance per row {float(0.5 * gap.sum(1).mean()):.4f}.", "",
                  "| truth | P(true cell), true | P(true cell), learned | P(next cell), true | P(next cell), learned |",
                  "|---|---|---|---|---|"]
        nxt = (torch.arange(C) + 1) % C
        for z in range(C):
            lines.append(f"| {z} | {float(true[z, z]):.3f} | {float(learned[z, z]):.3f} | {float(true[z, nxt[z]]):.3f} "
                         f"| {float(learned[z, nxt[z]]):.3f} |")
    return {"detector_likelihood.csv": "\n".join(rows) + "\n", "report.md": "\n".join(lines) + "\n"}
