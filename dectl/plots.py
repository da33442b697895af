"""Learning-curve figures: one function for a run's ``curve.png`` and a sweep's ``curves.png``.

A figure is a row of panels; a panel draws, per labelled group, the mean of its curves ``[runs, points]`` and, where
there are several runs (seeds or sessions), the 95% bootstrap confidence band of that mean (docs/SPEC.md §3.6).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dectl.stats import bootstrap_curve


@dataclass
class Panel:
    ylabel: str
    groups: Mapping[str, tuple[Sequence[float], np.ndarray]]
    """label -> (x [points], curves [runs, points])."""
    levels: Mapping[str, float] | None = None
    """label -> a value drawn as a dashed horizontal line across the panel (e.g. a fixed policy's return)."""


def plot_curves(path: Path, panels: Sequence[Panel], title: str = "", xlabel: str = "frames",
                legend: bool | None = None, dpi: int = 110) -> None:
    """``legend``: None draws one where a panel has several groups."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(panels), figsize=(max(7, 4 * len(panels)), 3.5), squeeze=False)
    for ax, panel in zip(axes[0], panels, strict=True):
        for label, (x, curves) in panel.groups.items():
            curves = np.atleast_2d(np.asarray(curves, dtype=float))
            n = min(len(x), curves.shape[1])
            if curves.shape[0] > 1:
                mean, lo, hi = bootstrap_curve(curves[:, :n])
                ax.fill_between(x[:n], lo, hi, alpha=0.2)
            else:
                mean = curves[0, :n]
            ax.plot(x[:n], mean, marker="." if curves.shape[0] == 1 else None, label=label)
        for i, (label, value) in enumerate((panel.levels or {}).items()):  # colours after the curves'
            ax.axhline(value, linestyle="--", linewidth=1.2, label=label, color=f"C{(len(panel.groups) + i) % 10}")
        ax.set_xlabel(xlabel)
        ax.set_ylabel(panel.ylabel)
        ax.grid(alpha=0.3)
        labels = [*panel.groups, *(panel.levels or {})]
        if legend or (legend is None and len(labels) > 1):
            if max(map(len, labels)) > 40:  # long labels: below the axes, not over the curves
                ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(0.0, -0.2))
            else:
                ax.legend(fontsize=7)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=dpi, bbox_inches="tight")  # a legend below the axes stays in the figure
    plt.close(fig)


def plot_simplex_example(path: Path, outputs: np.ndarray, posteriors: Mapping[str, np.ndarray], truth: int,
                         classes: Sequence[str], title: str = "", dpi: int = 110) -> None:
    """One object's classifier outputs [N, 3] on the 2-simplex (coloured by frame) beside each filter's posterior of
    the true class after every frame (``posteriors``: label -> [N])."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    corners = np.array([[0.0, 0.0], [1.0, 0.0], [0.5, np.sqrt(3) / 2]])
    xy = np.asarray(outputs, dtype=float) @ corners
    fig, (left, right) = plt.subplots(1, 2, figsize=(10, 4))
    left.plot(*np.vstack([corners, corners[:1]]).T, color="k", linewidth=0.8)
    points = left.scatter(xy[:, 0], xy[:, 1], c=np.arange(len(xy)), cmap="viridis", s=18)
    for k, (x, y) in enumerate(corners):
        left.annotate(classes[k] + (" (truth)" if k == truth else ""), (x, y), ha="center",
                      xytext=(0, -12 if y == 0 else 6), textcoords="offset points", fontsize=8)
    fig.colorbar(points, ax=left, label="frame")
    left.set_aspect("equal")
    left.axis("off")
    frames = np.arange(1, len(xy) + 1)
    for label, p in posteriors.items():
        right.plot(frames, p, label=label)
    right.set_xlabel("frames N")
    right.set_ylabel("posterior of the true class")
    right.set_ylim(-0.02, 1.02)
    right.grid(alpha=0.3)
    right.legend(fontsize=7)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    plt.close(fig)


def plot_draws(path: Path, traces: Mapping[str, np.ndarray], burn_in: int, title: str = "", dpi: int = 110) -> None:
    """Per parameter a row: each chain's trace over the sweeps ([chains, sweeps]; burn-in shaded) and the histogram
    of the draws after burn-in."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(traces), 2, figsize=(10, 2.6 * len(traces)), squeeze=False)
    for (trace_ax, hist_ax), (name, trace) in zip(axes, traces.items(), strict=True):
        trace = np.atleast_2d(np.asarray(trace, dtype=float))
        for chain in trace:
            trace_ax.plot(chain, linewidth=0.6)
        trace_ax.axvspan(0, burn_in, color="grey", alpha=0.15)
        trace_ax.set_ylabel(name)
        trace_ax.set_xlabel("sweep (burn-in shaded)")
        hist_ax.hist(trace[:, burn_in:].ravel(), bins=40, color="C0", alpha=0.8)
        hist_ax.set_xlabel(f"{name} (draws after burn-in)")
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
