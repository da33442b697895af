"""``algo=hbni_filtering``: every classification filter on the same classifier output streams (docs/SPEC.md §3.9;
claim C12, thesis Figs 3-2 to 3-6), as a procedure of the one runtime.

Per seed (``seeds`` runs, one run directory each): draw ``train_objects`` labelled streams of ``train_frames``
frames from ``env.train``, fit the filters that learn (the maximum-likelihood Dirichlet, HBNI by MCMC), draw
``objects`` test streams of ``env.frames`` frames (``env.test`` when ``env.shift``), run every filter on them and
write, for each N = 1…``env.frames``, each filter's filtering error (the share of objects whose most probable class
after N frames is wrong; a tie counts the truth's share of it) and the mean negative log posterior of the truth.
The job's directory gets ``report.md`` (the errors at ``report_frames`` with 95% bootstrap CIs over seeds and Welch
tests of HBNI against every other filter), ``curve.png`` (error and NLL vs N, every filter), ``example.png`` (one
object of the first seed on the simplex with each filter's posterior of its class over time), ``hyperparameters.png``
(κ and γ: each chain's trace and the draws) and ``model.pt`` (the first seed's HBNI draws: a detector model).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
import torch

from algorithms.base import Algorithm, BatchedRun, Procedure, seed_runs
from dectl.context import Outcome
from dectl.plots import Panel, plot_draws, plot_simplex_example
from dectl.schema import ConfigError, check_ranges, param
from dectl.stats import bootstrap_ci, welch_test
from envs.base import EnvInfo
from envs.classifier_streams import (
    ClassifierStreamsConfig,
    class_prior,
    labelled,
    streams,
    test_noise,
    test_theta,
)
from envs.perception.filters import SSBF, ClassPrior, DirichletMLE, MajorityVote, known_noise
from envs.perception.hbni import HBNIPrior, SamplerConfig
from envs.perception.hbni_filter import HBNIFilter, OnlineHBNIFilter, model_state

FILTERS = ("prior", "majority", "ssbf", "dirichlet_mle", "hbni", "hbni_online", "oracle")
"""Every filter, the controls first: the class prior alone, majority vote, SSBF, the flat (no hierarchy) fit, HBNI,
online HBNI and the oracle (the exact posterior of the true test noise)."""


@dataclass
class HBNIFilteringConfig:
    """Classification filters on classifier output streams (docs/SPEC.md §3.9)."""

    name: str = param("hbni_filtering", "algorithm name")
    filters: Any = param(help="the filters to compare (any of prior, majority, ssbf, dirichlet_mle, hbni, "
                              "hbni_online, oracle)", factory=lambda: list(FILTERS))
    objects: int = param(1000, "test objects per seed", ge=1)
    train_objects: int = param(60, "labelled training objects per seed", ge=1)
    train_frames: int = param(5, "frames of each labelled training object", ge=1)
    hbni: HBNIPrior = param(help="HBNI's hyperpriors and pooling", factory=HBNIPrior)
    sampler: SamplerConfig = param(help="HBNI's Markov chains", factory=SamplerConfig)
    object_spread: float = param(1.0, "online HBNI: σ of each object's log noise scale, log ρ ~ N(0, σ²)", gt=0.0)
    nodes: int = param(9, "online HBNI: Gauss–Hermite nodes over log ρ", ge=1, le=64)
    report_frames: Any = param(help="N at which report.md tabulates the errors", factory=lambda: [1, 2, 5, 10, 20, 50])

    def check(self, prefix: str) -> None:
        check_ranges(self.hbni, f"{prefix}.hbni")
        check_ranges(self.sampler, f"{prefix}.sampler")
        unknown = [f for f in self.filters if f not in FILTERS]
        if unknown or not self.filters or len(set(self.filters)) != len(self.filters):
            raise ConfigError(f"{prefix}.filters must list distinct filters of {', '.join(FILTERS)} (got "
                              f"{list(self.filters)}).")
        if not all(isinstance(n, int) and n >= 1 for n in self.report_frames):
            raise ConfigError(f"{prefix}.report_frames must be frame counts N ≥ 1 (got {list(self.report_frames)}).")


def filtering_error(posteriors: torch.Tensor, labels: torch.Tensor) -> torch.Tensor:
    """[N] the share of objects whose most probable class is wrong after each frame (posteriors [B, N, K]); a tie
    of t classes that includes the truth counts 1 − 1/t."""
    top = posteriors.max(-1, keepdim=True).values
    tied = posteriors >= top - 1e-12 * top.clamp(min=1.0)
    truth = tied.gather(-1, labels.view(-1, 1, 1).expand(-1, posteriors.shape[1], 1)).squeeze(-1)
    return 1 - (truth.to(torch.float64) / tied.sum(-1)).mean(0)


def truth_nll(posteriors: torch.Tensor, labels: torch.Tensor) -> torch.Tensor:
    """[N] the mean −log posterior of the true class after each frame (floored at 1e-300)."""
    p = posteriors.gather(-1, labels.view(-1, 1, 1).expand(-1, posteriors.shape[1], 1)).squeeze(-1)
    return -p.clamp(min=1e-300).log().mean(0)


class HBNIFilteringProcedure(Procedure):
    """The comparison (module docstring) on the runtime's context; resumes at the first seed not finished."""

    @classmethod
    def check(cls, exp) -> None:
        cfg, env = exp.algo, exp.env
        if env.recorded and "oracle" in cfg.filters:
            raise ConfigError("algo.filters lists oracle, which needs the true noise; recorded streams "
                              "(env.recorded) have none: leave oracle out.")

    def __init__(self, exp, ctx):
        super().__init__(exp, ctx)
        self.cfg, self.env = exp.algo, exp.env
        self.runs = exp.algorithm.runs_of(self.cfg, exp.top.seed, exp.top.seeds)
        self.columns = ["frames", *(f"error_{f}" for f in self.cfg.filters), *(f"nll_{f}" for f in self.cfg.filters)]
        if len(self.runs) > 1:
            self.children = [self.child(run) for run in self.runs]
            self.tables = [child.table("metrics.csv", self.columns) for child in self.children]
        else:
            self.children, self.tables = [], [ctx.table("metrics.csv", self.columns)]
        self.done, self.errors, self.first = 0, [], {}

    def state(self) -> dict:
        return {"done": self.done, "errors": self.errors, "first": _tensors(self.first)}

    def load(self, state: dict) -> None:
        self.done, self.errors, self.first = int(state["done"]), list(state["errors"]), _arrays(state["first"])

    # ------------------------------------------------------------------ one seed
    def data(self, generator: torch.Generator):
        """(labelled outputs, labels), (test outputs, labels, noise scales or None)."""
        cfg, env = self.cfg, self.env
        if env.recorded:
            outputs, labels = env.recorded_streams()
            if outputs.shape[0] <= cfg.train_objects:
                raise ConfigError(f"env.recorded holds {outputs.shape[0]} objects: more than "
                                  f"algo.train_objects={cfg.train_objects} are needed (the rest are the test set).")
            order = torch.randperm(outputs.shape[0], generator=generator)
            train, test = order[:cfg.train_objects], order[cfg.train_objects:][:cfg.objects]
            return (outputs[train], labels[train]), (outputs[test], labels[test], None)
        return labelled(env, cfg.train_objects, cfg.train_frames, generator), streams(env, cfg.objects, generator)

    def build(self, name: str, generator: torch.Generator):
        cfg, env, K = self.cfg, self.env, self.env.classes
        prior = class_prior(env)
        if name == "prior":
            return ClassPrior(K, prior)
        if name == "majority":
            return MajorityVote(K, prior)
        if name == "ssbf":
            return SSBF(K, prior)
        if name == "dirichlet_mle":
            return DirichletMLE(K, prior)
        if name == "hbni":
            return HBNIFilter(K, prior, cfg.hbni, cfg.sampler, generator)
        if name == "hbni_online":
            return OnlineHBNIFilter(K, prior, cfg.hbni, cfg.sampler, generator, cfg.object_spread, cfg.nodes)
        return known_noise(test_theta(env), test_noise(env).spread, prior)

    def seed(self, run: BatchedRun) -> dict[str, np.ndarray]:
        """Every filter on one seed's streams: error and NLL [N] per filter (and, for the first seed, what the
        figures and model.pt need)."""
        g = torch.Generator().manual_seed(run.seed)
        (train_y, train_z), (test_y, test_z, scales) = self.data(g)
        out, fitted = {}, None
        for name in self.cfg.filters:
            f = self.build(name, g)
            if name == "hbni_online" and fitted is not None:
                f.use(fitted.theta[0])  # the same draws as hbni: only the per-object scale differs
                f.fitted = fitted
            else:
                f.fit(train_y, train_z)
            if name in ("hbni", "hbni_online"):
                fitted = f.fitted
            posteriors = f.run(test_y)
            out[f"error_{name}"] = filtering_error(posteriors, test_z).numpy()
            out[f"nll_{name}"] = truth_nll(posteriors, test_z).numpy()
            if not self.first:
                out.setdefault("example", {})[name] = posteriors[0, :, test_z[0]].numpy()
                if name == "hbni_online" and scales is not None:
                    out["scales"] = np.stack([scales.numpy(), f.noise_scale().numpy()])
        if fitted is not None:
            out["fit"] = {"kappa": fitted.kappa_trace[0].numpy(), "gamma": fitted.gamma_trace[0].numpy(),
                          "rhat": fitted.rhat, "acceptance": fitted.acceptance[0].numpy(),
                          "model": model_state(fitted, self.env.classes, {"seed": run.seed})}
        out["example_outputs"], out["example_label"] = test_y[0].numpy(), int(test_z[0])
        return out

    def run(self) -> Outcome:
        ctx = self.ctx
        ctx.restore(self.load)
        bar = ctx.progress(len(self.runs), f"{self.cfg.name} on {self.env.name}", self.done, unit="seed")
        try:
            while self.done < len(self.runs):
                run, table = self.runs[self.done], self.tables[self.done]
                result = self.seed(run)
                for n in range(self.env.frames):
                    ctx.write(table, {"frames": n + 1, **{c: float(result[c][n]) for c in self.columns[1:]}}, n + 1,
                              prefix=f"{run.label}/" if run.label else "")
                self.errors.append({c: result[c].tolist() for c in self.columns[1:]})
                if not self.first:
                    self.first = {k: result[k] for k in ("example", "example_outputs", "example_label", "fit",
                                                        "scales") if k in result}
                self.done += 1
                bar.update(1)
                ctx.save_checkpoint(self.state())
        finally:
            bar.close()
        return self.finish()

    # ------------------------------------------------------------------ the report
    def finish(self) -> Outcome:
        ctx, cfg, env = self.ctx, self.cfg, self.env
        names, N = list(cfg.filters), env.frames
        errors = {f: np.array([e[f"error_{f}"] for e in self.errors]) for f in names}  # [seeds, N]
        nll = {f: np.array([e[f"nll_{f}"] for e in self.errors]) for f in names}
        shown = [n for n in cfg.report_frames if n <= N] or [N]
        report = self.report(names, errors, shown)
        fit = self.first.get("fit")
        if fit is not None:
            ctx.save("model.pt", fit["model"])
            plot_draws(ctx.run_dir / "hyperparameters.png", {"κ": fit["kappa"], "γ": fit["gamma"]},
                       cfg.sampler.burn_in, title=f"HBNI hyperparameters, seed {self.runs[0].seed}")
        if env.classes == 3:
            plot_simplex_example(ctx.run_dir / "example.png", self.first["example_outputs"], self.first["example"],
                                 self.first["example_label"], [f"class {k}" for k in range(3)],
                                 title="one object of the first seed")
        summaries = []
        for s, run in enumerate(self.runs):
            summary = {"seed": run.seed, "objects": cfg.objects, "frames": N,
                       **{f"final_error_{f}": float(errors[f][s, -1]) for f in names}}
            summaries.append(self.children[s].finish(summary) if self.children else summary)
        x = list(range(1, N + 1))
        panels = [Panel("filtering error", {f: (x, errors[f]) for f in names}),
                  Panel("−log posterior of the truth", {f: (x, nll[f]) for f in names})]
        final = {f"final_error_{f}": float(errors[f][:, -1].mean()) for f in names}
        summary = summaries[0] if not self.children else {"runs": [run.label for run in self.runs], **final}
        if fit is not None:
            summary = {**summary, "rhat": fit["rhat"], "acceptance": fit["acceptance"].tolist()}
        best = min(names, key=lambda f: final[f"final_error_{f}"])
        headline = (f"error at N={N}: " + ", ".join(f"{f} {final[f'final_error_{f}']:.3f}" for f in names)
                    + f" (lowest: {best}) | {len(self.runs)} seeds × {cfg.objects} objects in {ctx.wall():.1f} s")
        return ctx.finish(summary, report=report, panels=panels, title=f"{cfg.name} on {env.name}",
                          xlabel="frames N", headline=headline)

    def report(self, names: list[str], errors: dict[str, np.ndarray], shown: list[int]) -> str:
        env, cfg = self.env, self.cfg
        noise = "recorded streams" if env.recorded else (
            f"train noise {_noise_text(env.train)}" + (f"; test noise (shift) {_noise_text(env.test)}" if env.shift
                                                        else " (no shift)"))
        lines = [f"# {cfg.name}: {env.classes} classes, {noise}", "",
                 f"{len(self.runs)} seeds × {cfg.objects} test objects; {cfg.train_objects} labelled objects × "
                 f"{cfg.train_frames} frames per seed. Filtering error (share of objects whose most probable class "
                 "is wrong) after N frames, mean [95% bootstrap CI] over seeds.", "",
                 "| filter | " + " | ".join(f"N = {n}" for n in shown) + " |", "|---|" + "---|" * len(shown)]
        for f in names:
            lines.append(f"| {f} | " + " | ".join(_ci(errors[f][:, n - 1]) for n in shown) + " |")
        if "hbni" in names:
            lines += ["", f"Welch t-tests of hbni against each filter at N = {shown[-1]} (two-sided):", "",
                      "| vs | diff (hbni − other) | p |", "|---|---|---|"]
            for f in names:
                if f != "hbni":
                    a, b = errors["hbni"][:, shown[-1] - 1], errors[f][:, shown[-1] - 1]
                    lines.append(f"| {f} | {a.mean() - b.mean():+.4f} | {welch_test(a, b)[1]:.3g} |")
        fit = self.first.get("fit")
        if fit is not None:
            lines += ["", f"HBNI sampler (first seed): R̂ {_rhat_text(fit['rhat'])}; acceptance of the θ steps "
                          f"{', '.join(f'{a:.2f}' for a in fit['acceptance'])}."]
        scales = self.first.get("scales")
        if scales is not None and np.std(scales[0]) > 0:
            r = np.corrcoef(np.log(scales[0]), np.log(scales[1]))[0, 1]
            lines += ["", f"Online HBNI's adapted noise scale vs each object's true one (first seed): correlation of "
                          f"their logs {r:.3f}."]
        return "\n".join(lines) + "\n"


def _tensors(obj):
    """``obj`` with its numpy arrays as tensors (a checkpoint loads with ``weights_only``)."""
    if isinstance(obj, dict):
        return {k: _tensors(v) for k, v in obj.items()}
    return torch.from_numpy(obj) if isinstance(obj, np.ndarray) else obj


def _arrays(obj):
    if isinstance(obj, dict):
        return {k: v if k == "model" else _arrays(v) for k, v in obj.items()}
    return obj.numpy() if isinstance(obj, torch.Tensor) else obj


def _ci(values: np.ndarray) -> str:
    mean, lo, hi = bootstrap_ci(list(values))
    return f"{mean:.3f} [{lo:.3f}, {hi:.3f}]"


def _noise_text(noise) -> str:
    if noise.means is not None:
        return f"means {noise.means}, concentration {noise.concentration}, spread {noise.spread}"
    return (f"accuracy {noise.accuracy}, systematic {noise.systematic}, concentration {noise.concentration}, "
            f"spread {noise.spread}")


def _rhat_text(rhat: dict) -> str:
    return ", ".join(f"{k} {v:.3f}" for k, v in rhat.items()) if rhat else "n/a (one chain)"


class HBNIFiltering(Algorithm):
    """``algo=hbni_filtering``: the schema, capability flags and checks; :class:`HBNIFilteringProcedure` runs it."""

    name = "hbni_filtering"
    Config = HBNIFilteringConfig
    procedure = HBNIFilteringProcedure
    smoke: ClassVar[dict] = {"objects": 40, "train_objects": 30, "sampler": {"chains": 2, "burn_in": 50, "draws": 4,
                                                                            "thin": 2}}

    @classmethod
    def runs_of(cls, config: HBNIFilteringConfig, seed: int, seeds: int) -> list[BatchedRun]:
        return seed_runs(config, seed, seeds)

    @classmethod
    def check_env(cls, info: EnvInfo) -> None:
        if info.name != "classifier_streams":
            raise ConfigError(f"algo={cls.name} filters classifier output streams and needs env=classifier_streams "
                              f"(got env={info.name}).")
        super().check_env(info)


__all__ = ["HBNIFiltering", "ClassifierStreamsConfig", "filtering_error", "truth_nll"]
