"""Classification filters on classifier output streams (docs/SPEC.md §3.9): per-frame latency of one stream,
frames/s batched over streams, and the HBNI sampler's sweeps/s."""

from __future__ import annotations

import torch

from envs.perception.dirichlet import LabelledStats
from envs.perception.filters import SSBF, DirichletFilter, MajorityVote
from envs.perception.hbni import HBNIPrior, SamplerConfig, sample_posterior
from envs.perception.hbni_filter import HBNIFilter, OnlineHBNIFilter
from envs.perception.noise import NoiseConfig, noise_parameters
from envs.perception.streams import sample_streams
from experiments.benchmarks.timing import Timing, print_table

SWEEPS = 200
"""Sweeps of one timed HBNI sampler run (190 of burn-in, 10 kept)."""
NOISE = NoiseConfig(accuracy=0.3, systematic=0.8, concentration=4.0)
"""The C12 "systematic" level."""


def filters(classes: int, draws: int) -> dict:
    """Every filter of the table, the HBNI ones with ``draws`` posterior draws (64 in the C12 preset)."""
    theta = noise_parameters(NOISE, classes)
    samples = theta.expand(draws, -1, -1) * (1 + 0.05 * torch.randn(draws, classes, classes,
                                                                     generator=torch.Generator().manual_seed(0))).abs()
    return {"majority": MajorityVote(classes), "ssbf": SSBF(classes), "dirichlet (known θ)": DirichletFilter(theta),
            f"hbni ({draws} draws)": HBNIFilter(classes).use(samples),
            f"hbni_online ({draws} draws × 9 scales)": OnlineHBNIFilter(classes).use(samples)}


def bench_hbni(args) -> list[dict]:
    """One table: for each filter, frames/s through ``update`` (checks included) of one stream (per-frame latency:
    1 / rate) and of ``size`` streams at once (streams·frames/s); then the HBNI sampler's sweeps/s (4 chains) on
    the labelled statistics of one problem."""
    timing, rows = Timing.of(args), []
    g = torch.Generator().manual_seed(0)
    for classes in args.classes:
        theta = noise_parameters(NOISE, classes)
        prior = torch.full((classes,), 1 / classes, dtype=torch.float64)
        for name, f in filters(classes, args.draws).items():
            for batch in args.batches:
                frames = sample_streams(theta, prior, batch, 64, g)[0]
                f.reset(batch)
                state = {"t": 0}

                def update(f=f, frames=frames, state=state):
                    f.update(frames[:, state["t"] % 64])
                    state["t"] += 1

                rate = timing.rate(update, 50 if batch == 1 else 5)  # a large batch: a call is its own timing
                rows.append({"what": name, "classes": classes, "streams": batch, "frames_per_s": rate * batch,
                             "us_per_update": 1e6 / rate})
        y, z = sample_streams(theta, prior, 60, 5, g)
        stats = LabelledStats.of(y, z, classes)
        rate = timing.rate(lambda stats=stats: sample_posterior(stats, HBNIPrior(), SamplerConfig(
            chains=4, burn_in=SWEEPS - 10, draws=10, thin=1), g), 1)
        rows.append({"what": "hbni sampler sweep (4 chains)", "classes": classes, "streams": 1,
                     "frames_per_s": float("nan"), "us_per_update": 1e6 / (rate * SWEEPS)})
    print_table(rows, ["what", "classes", "streams", "frames_per_s", "us_per_update"])
    return rows
