"""The macro-observation model (docs/SPEC.md §3.9): classifier streams, the filters, the HBNI model and its sampler,
and algo=hbni_filtering. Known answers first (analytic posteriors, quadrature, simulation-based calibration), then
the behaviours claim C12 rests on, then bad input."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from conftest import run_cli, run_killed_in_checkpoint, smoke_config
from scipy import integrate, special
from scipy import stats as sps

from algorithms.perception.filtering import filtering_error, truth_nll
from dectl.outputs import read_metrics
from dectl.schema import ConfigError
from envs import make_env
from envs.perception.dirichlet import LabelledStats, dirichlet_mle
from envs.perception.filters import SSBF, DirichletFilter, DirichletMLE, MajorityVote, known_noise
from envs.perception.hbni import HBNIPrior, SamplerConfig, centre, inverse_gamma, sample_posterior
from envs.perception.hbni_filter import HBNIFilter, OnlineHBNIFilter, load_model, model_state
from envs.perception.noise import NoiseConfig, noise_parameters
from envs.perception.streams import check_outputs, log_outputs, sample_dirichlet, sample_streams
from envs.quadrotor.detector import FrameDetector, NoisyDetector, likelihood_report
from envs.quadrotor.env import QuadrotorConfig, make_detector
from runtime.config import validate
from runtime.run import run_experiment

F64 = torch.float64
MILD = NoiseConfig(accuracy=0.6, concentration=4.0)
SYSTEMATIC = NoiseConfig(accuracy=0.3, systematic=0.8, concentration=4.0)
"""The two unshifted noise levels of the C12 preset (conf/stream_noise/)."""


def gen(seed: int = 0) -> torch.Generator:
    return torch.Generator().manual_seed(seed)


def uniform(K: int) -> torch.Tensor:
    return torch.full((K,), 1 / K, dtype=F64)


def streams(noise: NoiseConfig, objects: int, frames: int, seed: int = 0, K: int = 3, prior=None):
    theta = noise_parameters(noise, K)
    return sample_streams(theta, uniform(K) if prior is None else prior, objects, frames, gen(seed), noise.spread)


def analytic_posterior(theta: np.ndarray, prior: np.ndarray, outputs: np.ndarray) -> np.ndarray:
    """[B, N, K] π_m ∏ₜ Dir(yₜ; θ_m) normalised after every frame, with scipy's Dirichlet density."""
    B, N, K = outputs.shape
    logpdf = np.stack([[[sps.dirichlet.logpdf(outputs[b, t], theta[m]) for m in range(K)] for t in range(N)]
                       for b in range(B)])  # [B, N, K]
    score = np.log(prior) + np.cumsum(logpdf, 1)
    return np.exp(score - special.logsumexp(score, -1, keepdims=True))


# ---------------------------------------------------------------------------------------------- known answers
def test_ssbf_is_the_normalised_product_of_the_outputs_and_ignores_their_order():
    prior = torch.tensor([0.5, 0.3, 0.2], dtype=F64)
    y, _ = streams(MILD, 20, 12, prior=prior)
    product = prior.numpy() * np.prod(y.numpy(), 1)
    final = SSBF(3, prior).run(y)[:, -1]
    np.testing.assert_allclose(final.numpy(), product / product.sum(-1, keepdims=True), rtol=0, atol=1e-12)
    shuffled = SSBF(3, prior).run(y[:, torch.randperm(12, generator=gen(1))])[:, -1]
    np.testing.assert_allclose(shuffled.numpy(), final.numpy(), rtol=0, atol=1e-12)


def test_the_known_theta_dirichlet_filter_is_the_analytic_posterior():
    theta = torch.tensor([[2.0, 0.7, 1.1], [0.4, 3.0, 0.9], [1.5, 1.5, 0.6]], dtype=F64)  # unequal totals
    prior = torch.tensor([0.2, 0.5, 0.3], dtype=F64)
    y, _ = sample_streams(theta, prior, 6, 8, gen())
    ours = DirichletFilter(theta, prior=prior).run(y).numpy()
    np.testing.assert_allclose(ours, analytic_posterior(theta.numpy(), prior.numpy(), y.numpy()), rtol=0, atol=1e-10)


@pytest.mark.parametrize("online", [False, True])
def test_hbni_with_its_hyperpriors_collapsed_to_point_masses_is_the_known_theta_posterior(online):
    kappa, gamma = 3.0, 0.8
    collapsed = HBNIPrior(pooling=math.inf, kappa=kappa, gamma=gamma)
    prior = torch.tensor([0.3, 0.3, 0.4], dtype=F64)
    train_y, train_z = streams(MILD, 30, 4, seed=1)
    test_y, _ = streams(SYSTEMATIC, 5, 8, seed=2)
    cls = OnlineHBNIFilter if online else HBNIFilter
    extra = {"nodes": 1} if online else {}  # one node: ρ = 1, the object has no noise scale of its own
    hbni = cls(3, prior, collapsed, SamplerConfig(chains=2, burn_in=5, draws=3, thin=1), gen(), **extra)
    ours = hbni.fit(train_y, train_z).run(test_y).numpy()
    theta = centre(torch.tensor(kappa, dtype=F64), torch.tensor(gamma, dtype=F64), 3).numpy()
    np.testing.assert_allclose(ours, analytic_posterior(theta, prior.numpy(), test_y.numpy()), rtol=0, atol=1e-10)


def test_the_oracle_integrates_each_objects_noise_scale():
    """known_noise(θ, σ): π_m ∫ ∏ₜ Dir(yₜ; ρθ_m) N(log ρ; 0, σ²) d log ρ, against scipy's adaptive quadrature."""
    theta = noise_parameters(MILD, 3)
    y, _ = sample_streams(theta, uniform(3), 3, 6, gen(), spread=0.7)
    ours = known_noise(theta, 0.7, nodes=30).run(y)[:, -1].numpy()
    for b in range(3):
        def integrand(x, m, b=b):
            return math.exp(sum(sps.dirichlet.logpdf(y[b, t].numpy(), math.exp(x) * theta[m].numpy())
                                for t in range(6))) * sps.norm.pdf(x, scale=0.7)
        marginal = np.array([integrate.quad(integrand, -6, 6, args=(m,))[0] for m in range(3)])
        np.testing.assert_allclose(ours[b], marginal / marginal.sum(), rtol=0, atol=1e-7)


def test_online_hbni_with_one_draw_is_the_oracle_that_integrates_the_noise_scale():
    """Online HBNI given a single posterior draw θ weights its noise-scale nodes by the prior over log ρ: it is
    known_noise(θ, σ) exactly."""
    theta = noise_parameters(MILD, 3)
    y, _ = sample_streams(theta, uniform(3), 5, 8, gen(3), spread=0.7)
    ours = OnlineHBNIFilter(3, object_spread=0.7, nodes=9).use(theta[None]).run(y)
    torch.testing.assert_close(ours, known_noise(theta, 0.7, nodes=9).run(y), rtol=0, atol=1e-12)


def two_class_grid(stats: LabelledStats, prior: HBNIPrior, m: int, points: int = 700):
    """Class m's posterior of θ_m = (θ_m0, θ_m1) given κ, γ (point masses) on a log grid: (θ0, θ1, weights)."""
    u = np.linspace(-7, 5, points)
    u0, u1 = np.meshgrid(u, u, indexing="ij")
    t0, t1 = np.exp(u0), np.exp(u1)
    n, logsum = float(stats.counts[0, m]), stats.logsum[0, m].numpy()
    loglik = n * (special.gammaln(t0 + t1) - special.gammaln(t0) - special.gammaln(t1)) + t0 * logsum[0] + \
        t1 * logsum[1]
    c0, c1 = (prior.kappa, prior.gamma) if m == 0 else (prior.gamma, prior.kappa)
    lam = prior.pooling
    logpost = loglik + lam * u0 - lam / c0 * t0 + lam * u1 - lam / c1 * t1  # Gamma priors, in log θ
    w = np.exp(logpost - logpost.max())
    return t0, t1, w / w.sum()


def two_class_data():
    theta = torch.tensor([[3.0, 1.0], [0.7, 2.0]], dtype=F64)
    labels = torch.tensor([0, 0, 0, 1, 1, 1])
    y, z = sample_streams(theta, uniform(2), 6, 4, gen(1), labels=labels)
    return LabelledStats.of(y, z, 2), HBNIPrior(pooling=2.0, kappa=2.5, gamma=1.0), y, z


def test_the_theta_steps_sample_the_posterior_that_quadrature_computes():
    stats, prior, _, _ = two_class_data()
    chains = 8
    post = sample_posterior(stats, prior, SamplerConfig(chains=chains, burn_in=500, draws=500, thin=4), gen(2))
    per_chain = post.theta[0].view(chains, -1, 2, 2).mean(1)  # [chains, K, K]
    mean, se = per_chain.mean(0), per_chain.std(0) / math.sqrt(chains)
    for m in range(2):
        t0, t1, w = two_class_grid(stats, prior, m)
        exact = np.array([(w * t0).sum(), (w * t1).sum()])
        assert np.all(np.abs(mean[m].numpy() - exact) < 4 * se[m].numpy() + 1e-3 * exact), (m, mean[m], exact)


def test_the_hbni_filter_is_the_posterior_predictive_that_quadrature_computes():
    """p(z = m | y_test, D) ∝ π_m ∫ ∏ₜ Dir(yₜ; θ_m) p(θ_m | D) dθ_m: the draws weigh the test frames' likelihood."""
    stats, prior, y, z = two_class_data()
    test_y, _ = sample_streams(torch.tensor([[3.0, 1.0], [0.7, 2.0]], dtype=F64), uniform(2), 4, 3, gen(3))
    hbni = HBNIFilter(2, None, prior, SamplerConfig(chains=8, burn_in=500, draws=400, thin=4), gen(2)).fit(y, z)
    ours = hbni.run(test_y)[:, -1].numpy()
    logs = log_outputs(test_y).sum(1).numpy()  # [B, K]
    evidence = np.zeros((4, 2))
    for m in range(2):
        t0, t1, w = two_class_grid(stats, prior, m)
        loglik = 3 * (special.gammaln(t0 + t1) - special.gammaln(t0) - special.gammaln(t1))
        for b in range(4):
            evidence[b, m] = (w * np.exp(loglik + (t0 - 1) * logs[b, 0] + (t1 - 1) * logs[b, 1])).sum()
    np.testing.assert_allclose(ours, evidence / evidence.sum(1, keepdims=True), rtol=0, atol=0.03)


def test_the_maximum_likelihood_dirichlet_solves_its_stationarity_equation_and_recovers_theta():
    theta = noise_parameters(SYSTEMATIC, 3)
    y, z = sample_streams(theta, uniform(3), 3000, 5, gen())
    stats = LabelledStats.of(y, z, 3)
    alpha = dirichlet_mle(stats.counts[0], stats.logsum[0])
    mean_log = stats.logsum[0] / stats.counts[0].unsqueeze(-1)
    residual = torch.digamma(alpha) - torch.digamma(alpha.sum(-1, keepdim=True)) - mean_log
    assert residual.abs().max() < 1e-8
    assert ((alpha - theta).abs() / theta).max() < 0.06


RECOVERY_TOLERANCE = 0.10
"""HBNI's posterior mean of every θ entry within 10% of the truth from 2,000 labelled frames per class (K = 3; the
posterior sd of an entry is 2–4% there)."""


def test_hbni_recovers_the_noise_parameters_from_labelled_streams():
    theta = noise_parameters(SYSTEMATIC, 3)
    labels = torch.arange(3).repeat_interleave(200)
    y, z = sample_streams(theta, uniform(3), 600, 10, gen(), labels=labels)
    hbni = HBNIFilter(3, None, HBNIPrior(), SamplerConfig(chains=4, burn_in=600, draws=50, thin=4), gen(1)).fit(y, z)
    estimate = hbni.fitted.theta[0].mean(0)
    assert ((estimate - theta).abs() / theta).max() < RECOVERY_TOLERANCE, estimate
    assert hbni.fitted.rhat["theta"] < 1.1 and 0.15 < float(hbni.fitted.acceptance.min()) < 0.5


def simulated_problems(K: int, problems: int, frames: int, prior: HBNIPrior, seed: int):
    """Hyperparameters, θ and labelled statistics drawn from the model itself (simulation-based calibration)."""
    g = gen(seed)
    kappa = inverse_gamma(torch.full((problems,), prior.kappa_shape, dtype=F64),
                          torch.full((problems,), prior.kappa_scale, dtype=F64), g)
    gamma = inverse_gamma(torch.full((problems,), prior.gamma_shape, dtype=F64),
                          torch.full((problems,), prior.gamma_scale, dtype=F64), g)
    shape = torch.full((problems, K, K), prior.pooling, dtype=F64)
    theta = torch._standard_gamma(shape, generator=g) * centre(kappa, gamma, K) / prior.pooling
    y = sample_dirichlet(theta.unsqueeze(2).expand(problems, K, frames, K).contiguous(), g)  # [P, K, N, K]
    stats = LabelledStats(torch.full((problems, K), float(frames), dtype=F64), log_outputs(y).sum(2))
    return kappa, gamma, stats


@pytest.mark.parametrize("K", [2, 3])
def test_simulation_based_calibration_of_kappa_and_gamma(K):
    """Talts et al.: the rank of the true κ (γ) among L posterior draws is uniform on 0…L when the sampler is right;
    χ² over 5 bins of 4 ranks, 400 problems of 5 frames per class, p > 0.001 (a wrong sampler gives p < 1e-6)."""
    prior = HBNIPrior()
    kappa, gamma, stats = simulated_problems(K, 400, 5, prior, seed=K)
    post = sample_posterior(stats, prior, SamplerConfig(chains=1, burn_in=300, draws=19, thin=15), gen(10 + K))
    for name, truth in (("kappa", kappa), ("gamma", gamma)):
        ranks = (getattr(post, name) < truth.unsqueeze(1)).sum(1)
        counts = torch.bincount(ranks, minlength=20).view(5, 4).sum(1).numpy()
        assert sps.chisquare(counts).pvalue > 1e-3, (name, counts)


# ---------------------------------------------------------------------------------------------- behaviours
def fitted_filters(noise: NoiseConfig, seed: int = 0, K: int = 3):
    train_y, train_z = streams(noise, 60, 5, seed=100 + seed, K=K)
    sampler = SamplerConfig(chains=2, burn_in=300, draws=16, thin=4)
    hbni = HBNIFilter(K, None, HBNIPrior(), sampler, gen(seed)).fit(train_y, train_z)
    online = OnlineHBNIFilter(K, None, HBNIPrior(), sampler, gen(seed)).use(hbni.draws)
    return {"majority": MajorityVote(K), "ssbf": SSBF(K), "dirichlet_mle": DirichletMLE(K).fit(train_y, train_z),
            "hbni": hbni, "hbni_online": online, "oracle": known_noise(noise_parameters(noise, K), noise.spread)}


def errors_of(filters: dict, noise: NoiseConfig, objects: int = 1000, frames: int = 50, seed: int = 0):
    y, z = streams(noise, objects, frames, seed=seed)
    return {name: filtering_error(f.run(y), z).numpy() for name, f in filters.items()}


def test_filtering_error_falls_to_zero_with_frames_where_the_classes_differ():
    errors = errors_of(fitted_filters(MILD), MILD)
    for name, error in errors.items():
        assert error[49] < 0.005 and error[49] < error[4] < error[0], (name, error[[0, 4, 49]])


def test_noise_agnostic_filters_fail_under_systematic_confusion_where_hbni_does_not():
    """Class m's mean output favours m + 1: SSBF and majority vote converge to the wrong class, HBNI to the truth."""
    errors = errors_of(fitted_filters(SYSTEMATIC), SYSTEMATIC)
    assert errors["ssbf"][49] > 0.95 and errors["majority"][49] > 0.95
    assert errors["hbni"][49] < 0.01 and errors["hbni_online"][49] < 0.01 and errors["oracle"][49] < 0.01


def test_online_hbni_adapts_each_objects_noise_scale_after_a_loss_of_confidence():
    """Trained where classes differ in confidence, tested after every concentration falls to a quarter (the C12
    'blur' shift): the stale fit mistakes low confidence for the least confident class; the online variant's
    per-object scale follows each object's own (log-correlation > 0.8) and keeps the error low."""
    train = NoiseConfig(accuracy=0.6, concentration=[12.0, 4.0, 1.5])
    test = NoiseConfig(accuracy=0.6, concentration=[3.0, 1.0, 0.375], spread=0.5)
    filters = fitted_filters(train)
    y, z, scales = sample_streams(noise_parameters(test, 3), uniform(3), 1000, 20, gen(5), 0.5, with_scales=True)
    stale = filtering_error(filters["hbni"].run(y), z)[-1]
    online = filtering_error(filters["hbni_online"].run(y), z)[-1]
    assert stale > 0.2 and online < 0.05, (stale, online)
    adapted = filters["hbni_online"].noise_scale()
    true_scale = scales * 0.25  # relative to the training concentrations
    assert np.corrcoef(true_scale.log().numpy(), adapted.log().numpy())[0, 1] > 0.8


def test_filtering_error_counts_a_tie_with_the_truth_as_its_share():
    posteriors = torch.tensor([[[0.5, 0.5, 0.0], [1 / 3, 1 / 3, 1 / 3], [0.2, 0.7, 0.1]]], dtype=F64)
    np.testing.assert_allclose(filtering_error(posteriors, torch.tensor([0])).numpy(), [0.5, 2 / 3, 1.0])
    np.testing.assert_allclose(truth_nll(posteriors, torch.tensor([1])).numpy(), -np.log([0.5, 1 / 3, 0.7]))


def test_majority_vote_is_the_share_of_frames_each_class_tops():
    y = torch.tensor([[[0.7, 0.2, 0.1], [0.1, 0.8, 0.1], [0.6, 0.3, 0.1]]], dtype=F64)
    np.testing.assert_allclose(MajorityVote(3).run(y)[0].numpy(), [[1, 0, 0], [0.5, 0.5, 0], [2 / 3, 1 / 3, 0]])


def test_a_saved_model_filters_as_the_fitted_one_and_refuses_another_class_count(tmp_path):
    train_y, train_z = streams(MILD, 30, 5)
    hbni = HBNIFilter(3, None, HBNIPrior(), SamplerConfig(chains=2, burn_in=50, draws=4, thin=2), gen()).fit(train_y,
                                                                                                      train_z)
    path = tmp_path / "model.pt"
    torch.save(model_state(hbni.fitted, 3), path)
    test_y, _ = streams(MILD, 10, 6, seed=3)
    loaded = HBNIFilter(3).use(load_model(path, 3, "model")["theta"])
    assert torch.equal(loaded.run(test_y), hbni.run(test_y))
    with pytest.raises(ConfigError, match="fitted for 3 classes but 9 are needed"):
        load_model(path, 9, "env.detector_model")
    with pytest.raises(ConfigError, match="is not a file"):
        load_model(tmp_path / "missing.pt", 3, "env.detector_model")


def test_the_classification_domain_rewards_correct_declarations_and_draws_its_frames_from_the_noise():
    env = make_env({"name": "classifier_streams", "frames": 4, "n_agents": 2,
                    "train": {"accuracy": 0.9, "concentration": 200.0}}, num_envs=256, seed=0)
    td = env.reset()
    frames = td.get(("agents", "observation"))
    assert torch.allclose(frames.sum(-1), torch.ones(256, 2), atol=1e-5)
    truth = env.label.clone()
    assert (frames.argmax(-1) == truth.view(-1, 1)).float().mean() > 0.95  # a 0.9-accurate, confident classifier
    action = torch.stack([truth, (truth + 1) % 3], -1)
    td.set(("agents", "action"), action)
    out, _ = env.step_and_maybe_reset(td)
    assert torch.allclose(out.get(("next", "agents", "reward")), torch.full((256, 2, 1), 0.5))


# ---------------------------------------------------------------------------------------------- the procedure
def hbni_config(**env):
    return smoke_config({"name": "classifier_streams", "frames": 6, **env},
                        {"name": "hbni_filtering", "objects": 30, "train_objects": 12, "report_frames": [1, 6],
                         "sampler": {"chains": 2, "burn_in": 20, "draws": 3, "thin": 1}})


def test_the_procedure_writes_every_filters_error_per_frame_count_and_its_figures(tmp_path):
    cfg = {**hbni_config(), "seeds": 2}
    summary = run_experiment(validate(cfg), tmp_path).summary
    rows = read_metrics(tmp_path / "seed=1" / "metrics.csv")
    assert [r["frames"] for r in rows] == [1, 2, 3, 4, 5, 6]
    assert {f"error_{f}" for f in ("prior", "ssbf", "hbni", "oracle")} <= set(rows[0])
    assert all(r["error_prior"] == pytest.approx(2 / 3) for r in rows)  # every class tied under the uniform prior
    assert summary["runs"] == ["seed=0", "seed=1"]
    for name in ("report.md", "curve.png", "example.png", "hyperparameters.png", "model.pt"):
        assert (tmp_path / name).stat().st_size > 0
    assert "| hbni |" in (tmp_path / "report.md").read_text()


@pytest.mark.slow
def test_the_procedure_resumes_after_a_kill_and_reproduces_the_run(tmp_path, monkeypatch):
    cfg = {**hbni_config(), "seeds": 3}
    run_experiment(validate(cfg), tmp_path / "whole")
    run_killed_in_checkpoint(validate(cfg), tmp_path / "cut", monkeypatch, which=2)
    run_experiment(validate({**cfg, "resume": str(tmp_path / "cut")}), tmp_path / "cut", resume=True)
    for seed in ("seed=0", "seed=1", "seed=2"):
        assert read_metrics(tmp_path / "cut" / seed / "metrics.csv") == read_metrics(
            tmp_path / "whole" / seed / "metrics.csv")


def test_recorded_streams_replace_the_synthetic_ones(tmp_path):
    y, z = streams(SYSTEMATIC, 80, 6)
    np.savez(tmp_path / "rec.npz", outputs=y.numpy(), labels=z.numpy())
    cfg = hbni_config(recorded=str(tmp_path / "rec.npz"))
    cfg["algo"]["filters"] = ["ssbf", "hbni"]
    run_experiment(validate(cfg), tmp_path / "run")
    rows = read_metrics(tmp_path / "run" / "metrics.csv")
    assert rows[-1]["error_ssbf"] > 0.8 and rows[-1]["error_hbni"] < 0.3  # the systematic noise, learned from data


# ---------------------------------------------------------------------------------------------- the detector seam
QUADROTOR = {"name": "quadrotor", "timestep": 0.02, "hover_time": 0.4, "spacing": 1.0, "horizon": 8}
"""The smoke matrix's quick quadrotor (tests/test_run.py)."""
HARD = NoiseConfig(accuracy=0.35, systematic=0.5, concentration=3.0)
"""A noise that leaves a classifier of 4 cells unsure after one or two frames."""


def surveyed(detector, per_cell: int, seed: int) -> torch.Tensor:
    """[cells, cells + 1] the report frequencies of ``observe`` (a vehicle per survey, the environment's draws)."""
    g = gen(seed)
    truth = torch.arange(detector.cells).repeat_interleave(per_cell).view(-1, 1)
    reported = detector.observe(truth, lambda *shape: torch.rand(shape, generator=g, dtype=F64), g).flatten()
    counts = torch.zeros(detector.cells, detector.cells + 1, dtype=F64)
    counts.index_put_((truth.flatten(), reported), torch.ones(len(reported), dtype=F64), accumulate=True)
    return counts / per_cell


def within_ci(a: torch.Tensor, b: torch.Tensor, n_a: int, n_b: int | None) -> bool:
    """Every entry of two frequency tables within 4.5 standard errors of their difference (n_b None: b exact)."""
    p = ((a * n_a + b * n_b) / (n_a + n_b)) if n_b else b
    se = torch.sqrt(p * (1 - p) * (1 / n_a + (1 / n_b if n_b else 0)))
    return bool(((a - b).abs() <= 4.5 * se + 1e-12).all())


def test_the_noisy_detector_reproduces_its_exact_likelihood_table():
    detector = NoisyDetector(9, 0.3, 0.2)
    table = detector.likelihood()
    assert torch.allclose(table.sum(1), torch.ones(9, dtype=F64))
    assert table[0, 0] == pytest.approx(0.7 * 0.8) and table[0, 1] == pytest.approx(0.7 * 0.2 / 8)
    assert within_ci(surveyed(detector, 20_000, 0), table, 20_000, None)


def test_the_ssbf_detector_reports_the_argmax_of_the_product_of_its_frames():
    """Known answer: with a uniform prior SSBF reports argmax ∏ₜ yₜ, yₜ ~ Dir(θ_truth); numpy's own Dirichlet sampler
    gives the reference frequencies (3 frames: a filter that read only the first or the last frame fails)."""
    theta = noise_parameters(HARD, 4)
    detector = FrameDetector("ssbf", theta, SSBF(4, check=False), frames=3, flicker=0.25)
    table = detector.likelihood(20_000, gen(1))
    rng = np.random.default_rng(0)
    reference = np.stack([np.bincount(rng.dirichlet(theta[m].numpy(), (20_000, 3)).prod(1).argmax(1), minlength=4)
                          / 20_000 for m in range(4)]) * 0.75
    assert within_ci(table[:, :4], torch.from_numpy(reference), 20_000, 20_000)
    assert torch.equal(table[:, 4], torch.full((4,), 0.25, dtype=F64))


@pytest.mark.parametrize("name", ["ssbf", "hbni"])
def test_a_frame_detector_reproduces_its_confusion_frequencies_within_a_confidence_interval(name):
    """What a vehicle's detector reports (``observe``, the environment's draws) against the likelihood table a run
    reports (simulated from other draws): every entry within the CI of the difference, the miss rate kept."""
    theta = noise_parameters(HARD, 4)
    if name == "ssbf":
        classifier, model = SSBF(4, check=False), None
    else:
        y, z = sample_streams(theta, uniform(4), 80, 5, gen(3))
        classifier = HBNIFilter(4, None, HBNIPrior(), SamplerConfig(chains=2, burn_in=300, draws=8, thin=4),
                                gen(4), check=False).fit(y, z)
        model = classifier.draws
    detector = FrameDetector(name, theta, classifier, frames=2, flicker=0.3, model=model)
    table = detector.likelihood(10_000, gen(5))
    observed = surveyed(detector, 10_000, 6)
    wrong = table[:, :4].sum(1) - table.diagonal()
    assert float(wrong.min()) > 0.05  # a detector that confuses: the test compares more than a diagonal
    assert within_ci(observed, table, 10_000, 10_000)
    assert within_ci(observed[:, 4], torch.full((4,), 0.3, dtype=F64), 10_000, None)


def test_the_hbni_detector_reports_the_true_cell_where_ssbf_reports_the_confused_one_and_learns_its_likelihood():
    """The quadrotor's default frame noise (9 cells, cell m's outputs favour m + 1): given a sighting SSBF reports
    m + 1 most of the time, HBNI the truth; the likelihood HBNI learned is the true one within 0.02 per entry."""
    reports = {}
    for name in ("ssbf", "hbni"):
        detector = make_detector(QuadrotorConfig(detector=name), 9)
        table = detector.likelihood(500, gen(7)) / 0.7  # given a sighting
        reports[name] = (table.diagonal().mean(), table[torch.arange(9), (torch.arange(9) + 1) % 9].mean())
    assert reports["ssbf"][0] < 0.3 and reports["ssbf"][1] > 0.6
    assert reports["hbni"][0] > 0.95
    learned = detector.likelihood(500, gen(8), learned=True)
    assert (learned - detector.likelihood(500, gen(9))).abs().max() < 0.02


def test_a_detectors_learned_likelihood_comes_from_its_own_model_and_is_what_the_run_writes():
    """A filter that believes mild noise where the classifier's is systematic: frames of its model are classified
    correctly, frames of the truth as the next cell, so the learned and the true tables differ; the run's CSV holds
    both as ``likelihood`` computes them."""
    true_theta, believed = noise_parameters(SYSTEMATIC, 3), noise_parameters(MILD, 3)
    detector = FrameDetector("hbni", true_theta, HBNIFilter(3, check=False).use(believed[None]), 5, 0.2,
                             model=believed[None], fit="a test's")
    g = gen(5)
    true, learned = detector.likelihood(400, g), detector.likelihood(400, g, learned=True)
    assert learned.diagonal().mean() > 0.6 and true.diagonal().mean() < 0.3
    rows = likelihood_report(detector, 400, gen(5))["detector_likelihood.csv"].splitlines()
    assert rows[0] == "truth,report,p_true,p_learned"
    for row in rows[1:]:
        z, r, p_true, p_learned = row.split(",")
        r = 3 if r == "missed" else int(r)
        assert float(p_true) == pytest.approx(float(true[int(z), r]), abs=1e-6)
        assert float(p_learned) == pytest.approx(float(learned[int(z), r]), abs=1e-6)


@pytest.mark.parametrize("options,message", [
    ({"detector": "camera"}, "env.detector='camera' is not a detector; choose one of noisy, ssbf, hbni."),
    ({"detector": "hbni", "detector_frames": 0}, r"env.detector_frames must be ≥ 1 \(got 0\)"),
    ({"detector": "ssbf", "detector_model": "model.pt"}, "env.detector_model is an HBNI model but env.detector=ssbf"),
    ({"detector": "hbni", "detector_noise": {"concentration": [1.0, 2.0]}},
     "env.detector_noise.concentration lists 2 values but there are 9 classes"),
])
def test_bad_detector_settings_are_refused_in_one_sentence(options, message):
    with pytest.raises(ConfigError, match=message):
        validate(smoke_config({**QUADROTOR, **options}, {"name": "random"}))


def test_the_hbni_detector_filters_with_a_saved_model_and_refuses_one_for_another_class_count(tmp_path):
    sampler = SamplerConfig(chains=1, burn_in=10, draws=2, thin=1)
    y9, z9 = sample_streams(noise_parameters(SYSTEMATIC, 9), uniform(9), 90, 3, gen(1))
    nine = HBNIFilter(9, None, HBNIPrior(), sampler, gen()).fit(y9, z9)
    torch.save(model_state(nine.fitted, 9), tmp_path / "nine.pt")
    detector = make_detector(QuadrotorConfig(detector="hbni", detector_model=str(tmp_path / "nine.pt")), 9)
    assert torch.equal(detector.model, nine.draws) and torch.equal(detector.classifier.draws, nine.draws)
    y, z = streams(MILD, 30, 5)
    three = HBNIFilter(3, None, HBNIPrior(), sampler, gen()).fit(y, z)
    torch.save(model_state(three.fitted, 3), tmp_path / "three.pt")
    with pytest.raises(ConfigError, match="env.detector_model=.* was fitted for 3 classes but 9 are needed"):
        validate(smoke_config({**QUADROTOR, "detector": "hbni", "detector_model": str(tmp_path / "three.pt")},
                              {"name": "random"}))


@pytest.mark.slow
@pytest.mark.parametrize("detector", ["noisy", "ssbf", "hbni"])
def test_dec_hdrqn_trains_on_each_detector_and_the_run_reports_its_likelihood(detector, tmp_path):
    algo = {"name": "dec_hdrqn", "num_envs": 4, "batch_size": 8, "buffer_episodes": 16, "warmup_episodes": 2,
            "updates_per_frame": 0.05}
    cfg = smoke_config({**QUADROTOR, "detector": detector, "detector_surveys": 200}, algo)
    summary = run_experiment(validate(cfg), tmp_path).summary
    rows = read_metrics(tmp_path / "metrics.csv")
    assert summary["status"] == "completed" and rows[-1]["updates"] > 0
    table = (tmp_path / "detector_likelihood.csv").read_text().splitlines()
    assert len(table) == 1 + 9 * 10 and table[0].endswith("p_learned") == (detector == "hbni")
    assert f"The {detector} detector's macro-observation likelihood" in (tmp_path / "report.md").read_text()


@pytest.mark.slow
def test_an_unknown_detector_stops_the_cli_with_one_sentence_and_exit_code_2(tmp_path):
    proc = run_cli("run.py", "algo=random", "env=quadrotor", "env.detector=camera", cwd=tmp_path)
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines()[-1] == ("error: env.detector='camera' is not a detector; choose one of "
                                                    "noisy, ssbf, hbni.")


# ---------------------------------------------------------------------------------------------- bad input
@pytest.mark.parametrize("bad,message", [
    (lambda y: y - 0.5, "negative entries"),
    (lambda y: y.masked_fill(torch.rand(y.shape, generator=gen()) < 0.1, math.nan), "NaN entries"),
    (lambda y: y * 1.2, "do not sum to 1"),
    (lambda y: torch.cat([y, torch.zeros(*y.shape[:-1], 1, dtype=F64)], -1), "have 4 classes but the model has 3"),
])
def test_every_filter_refuses_outputs_that_are_not_probability_vectors(bad, message):
    y, _ = streams(MILD, 4, 3)
    for f in (SSBF(3), MajorityVote(3), DirichletFilter(noise_parameters(MILD, 3)), HBNIFilter(3)):
        with pytest.raises(ConfigError, match=message):
            f.update(bad(y)[:, 0])
        with pytest.raises(ConfigError, match=message):
            f.run(bad(y))
    check_outputs(y + 1e-5 / 3, 3)  # within the stated tolerance


@pytest.mark.parametrize("env,message", [
    ({"frames": 0}, r"env.frames must be ≥ 1 \(got 0\)"),
    ({"prior": [0.5, 0.6, 0.1]}, "env.prior sums to 1.2, not 1"),
    ({"train": {"means": [[0.5, 0.5, 0.1], [0.2, 0.6, 0.2], [0.1, 0.1, 0.8]]}}, r"env.train.means\[0\] sums to 1.1"),
    ({"train": {"accuracy": 0.5, "systematic": 1.0}}, "env.train.systematic=1 leaves"),
    ({"shift": True, "test": {"concentration": [1.0, 2.0]}}, "env.test.concentration lists 2 values"),
])
def test_bad_stream_settings_are_refused_in_one_sentence(env, message):
    with pytest.raises(ConfigError, match=message):
        validate(hbni_config(**env))


def test_recorded_outputs_that_are_not_probability_vectors_are_refused(tmp_path):
    y, z = streams(MILD, 20, 4)
    bad = y.clone()
    bad[3, 1, 0] = -0.2
    np.savez(tmp_path / "bad.npz", outputs=bad.numpy(), labels=z.numpy())
    with pytest.raises(ConfigError, match="hold negative entries"):
        validate(hbni_config(recorded=str(tmp_path / "bad.npz")))
    np.savez(tmp_path / "four.npz", outputs=np.full((20, 4, 4), 0.25), labels=z.numpy())
    with pytest.raises(ConfigError, match="have 4 classes but the model has 3"):
        validate(hbni_config(recorded=str(tmp_path / "four.npz")))


def test_algo_hbni_filtering_needs_the_stream_domain():
    with pytest.raises(ConfigError, match="needs env=classifier_streams"):
        validate(smoke_config({"name": "mast"}, {"name": "hbni_filtering"}))


@pytest.mark.slow
def test_bad_outputs_stop_the_cli_with_one_sentence_and_exit_code_2(tmp_path):
    np.savez(tmp_path / "nan.npz", outputs=np.full((5, 3, 3), math.nan), labels=np.zeros(5, dtype=int))
    proc = run_cli("run.py", "algo=hbni_filtering", "env=classifier_streams", f"env.recorded={tmp_path / 'nan.npz'}",
                   cwd=tmp_path)
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines()[-1].startswith("error: the outputs of env.recorded=")
    assert "NaN" in proc.stderr
