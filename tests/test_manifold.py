"""Tests of gmctl.manifold: GMM with BIC (Alg. 2), Eq. 6, and the evolution step (Alg. 1)."""

from __future__ import annotations

import logging

import numpy as np
import pytest
from scipy.stats import multivariate_normal

from gmctl.errors import InputError, InsufficientDataError
from gmctl.hand.model import LOWER, UPPER
from gmctl.manifold.evolve import PRESETS, EvolutionParams, evolve, sample_gaussian_free
from gmctl.manifold.gmm import Mixture, fit_gmm_bic
from gmctl.manifold.novelty import neighbourhood_integral, new_sample_counts

CENTRES = np.array(
    [
        [0.0, 0.3, 0.6, 0.3, 0.6, 0.3, 0.6],
        [np.pi / 3, -0.3, 0.6, -0.3, 0.6, -0.3, 0.6],
    ]
)


class BallChecker:
    """Configurations inside a joint-space ball are 'in collision'; counts its calls."""

    def __init__(self, center, radius):
        self.center = np.asarray(center, dtype=float)
        self.radius = float(radius)
        self.calls = 0

    def in_collision(self, joints):
        self.calls += 1
        joints = np.asarray(joints)
        assert joints.ndim == 2 and joints.shape[1] == 7
        return np.linalg.norm(joints - self.center, axis=1) < self.radius


@pytest.fixture
def checker():
    return BallChecker([0.8, 1.2, 1.2, 1.2, 1.2, 1.2, 1.2], 0.9)


def uniform_free(n, checker, seed):
    rng = np.random.default_rng(seed)
    draw = rng.uniform(LOWER, UPPER, (3 * n, 7))
    return draw[~checker.in_collision(draw)][:n]


def cluster_experiences(rng, per_cluster=20, std=0.15):
    return np.clip(
        np.concatenate([rng.normal(c, std, (per_cluster, 7)) for c in CENTRES]), LOWER, UPPER
    )


def small_params(**changes):
    """Fast constants (beta 0.032, rho 0.05: a novel experience draws tens of samples even at a
    test-sized manifold) for the mechanics of Alg. 1; EM on all points. The slow defaults are
    calibrated in bench/bench_manifold.py."""
    return EvolutionParams(beta=0.032, rho=0.05).with_(
        **{"n_samples": 3000, "m_max": 6, "max_fit_samples": None, **changes})


# ---------------------------------------------------------------- gmm.py


def random_mixture(rng, m=3, d=7, spread=1.0):
    weights = rng.dirichlet(np.ones(m))
    means = rng.normal(0.0, spread, (m, d))
    a = rng.normal(size=(m, d, d)) * 0.2
    covariances = a @ np.transpose(a, (0, 2, 1)) + 0.05 * np.eye(d)
    return Mixture(weights, means, covariances)


def test_mixture_log_pdf_matches_scipy():
    rng = np.random.default_rng(0)
    mix = random_mixture(rng)
    X = rng.normal(size=(50, 7))
    expected = np.log(
        sum(w * multivariate_normal(mu, cov).pdf(X) for w, mu, cov in zip(mix.weights, mix.means, mix.covariances, strict=True))
    )
    np.testing.assert_allclose(mix.log_pdf(X), expected, rtol=1e-10)


def test_mixture_log_pdf_far_away_is_finite():
    mix = random_mixture(np.random.default_rng(1))
    value = mix.log_pdf(np.full((1, 7), 100.0))
    assert np.isfinite(value).all() and value[0] < -1e3


def test_mixture_arrays_roundtrip():
    mix = random_mixture(np.random.default_rng(2))
    arrays = mix.to_arrays()
    assert set(arrays) == {"weights", "means", "covariances"}
    assert all(isinstance(v, np.ndarray) for v in arrays.values())
    back = Mixture.from_arrays(arrays)
    X = np.random.default_rng(3).normal(size=(10, 7))
    np.testing.assert_array_equal(back.log_pdf(X), mix.log_pdf(X))


def test_mixture_refuses_bad_arrays():
    mix = random_mixture(np.random.default_rng(4))
    arrays = mix.to_arrays()
    with pytest.raises(InputError, match="shapes"):
        Mixture.from_arrays({**arrays, "means": arrays["means"][:2]})
    with pytest.raises(InputError, match="sum to 1"):
        Mixture.from_arrays({**arrays, "weights": arrays["weights"] * 2})
    with pytest.raises(InputError, match="lack"):
        Mixture.from_arrays({"weights": arrays["weights"]})


def known_three_component_sample(n, seed):
    """n points from 3 well-separated 7-D Gaussians (weights 0.5, 0.3, 0.2)."""
    rng = np.random.default_rng(seed)
    means = np.array([np.zeros(7), np.full(7, 1.5), np.r_[np.full(4, -1.5), np.full(3, 1.5)]])
    counts = rng.multinomial(n, [0.5, 0.3, 0.2])
    return np.concatenate([rng.normal(mu, 0.2, (k, 7)) for mu, k in zip(means, counts, strict=True)]), means


def test_bic_chooses_the_true_number_of_components():
    X, means = known_three_component_sample(3000, seed=5)
    mix, bic = fit_gmm_bic(X, m_max=6, seed=0)
    assert mix.n_components == 3
    assert bic.shape == (6,)
    assert np.nanargmin(bic) == 2
    # The fitted means are the true ones (in some order).
    dist = np.linalg.norm(mix.means[:, None, :] - means[None, :, :], axis=2)
    assert dist.min(axis=1).max() < 0.05
    np.testing.assert_allclose(np.sort(mix.weights), [0.2, 0.3, 0.5], atol=0.03)


def test_bic_on_a_subsample_chooses_the_same_m_as_on_the_full_set():
    X, _ = known_three_component_sample(8000, seed=6)
    sub, bic_sub = fit_gmm_bic(X, m_max=5, seed=1, max_fit_samples=2000)
    full, bic_full = fit_gmm_bic(X, m_max=5, seed=1, max_fit_samples=None)
    assert sub.n_components == full.n_components == 3
    # The BIC reported is that of the subsample (fewer points: smaller magnitude).
    assert abs(bic_sub[2]) < abs(bic_full[2])


def test_bic_early_stop_and_full_loop():
    X, _ = known_three_component_sample(2000, seed=7)
    _, bic_stop = fit_gmm_bic(X, m_max=8, seed=2, patience=2)
    assert np.isnan(bic_stop[-1]) and np.isfinite(bic_stop[:5]).all()
    _, bic_all = fit_gmm_bic(X, m_max=6, seed=2, patience=None)
    assert np.isfinite(bic_all).all()
    np.testing.assert_array_equal(bic_all[:5], bic_stop[:5])


def test_fit_gmm_bic_is_deterministic():
    X, _ = known_three_component_sample(2000, seed=8)
    a, bic_a = fit_gmm_bic(X, m_max=4, seed=3, max_fit_samples=1000)
    b, bic_b = fit_gmm_bic(X, m_max=4, seed=3, max_fit_samples=1000)
    np.testing.assert_array_equal(a.means, b.means)
    np.testing.assert_array_equal(bic_a, bic_b)


def test_fit_gmm_bic_refuses_bad_input():
    with pytest.raises(InputError, match="shape"):
        fit_gmm_bic(np.zeros(10))
    with pytest.raises(InputError, match="NaN"):
        fit_gmm_bic(np.full((100, 7), np.nan))
    with pytest.raises(InsufficientDataError, match="samples"):
        fit_gmm_bic(np.zeros((5, 7)))
    with pytest.raises(InputError, match="m_max"):
        fit_gmm_bic(np.zeros((100, 7)), m_max=0)


# ---------------------------------------------------------------- novelty.py


@pytest.mark.parametrize("sigma", [0.05, 0.3])
def test_neighbourhood_integral_matches_numerical_integration(sigma):
    """Eq. 6's integral of g(theta | theta_e, sigma I) p(theta | Omega), d = 2, on a fine grid."""
    mix = Mixture(
        [0.35, 0.65],
        [[-0.5, 0.2], [0.8, -0.4]],
        [[[0.20, 0.05], [0.05, 0.10]], [[0.08, -0.03], [-0.03, 0.15]]],
    )
    theta_e = np.array([[0.0, 0.0], [1.0, -0.5], [-1.5, 1.0]])
    axis = np.linspace(-4.5, 4.5, 451)
    grid = np.stack(np.meshgrid(axis, axis, indexing="ij"), axis=-1).reshape(-1, 2)
    p = np.exp(mix.log_pdf(grid))
    cell = (axis[1] - axis[0]) ** 2
    # g(theta | theta_e, sigma I) for every experience and grid point, (3, G).
    sq = ((grid[None, :, :] - theta_e[:, None, :]) ** 2).sum(axis=2)
    g = np.exp(-0.5 * sq / sigma) / (2.0 * np.pi * sigma)
    numerical = (g * p[None, :]).sum(axis=1) * cell
    closed = neighbourhood_integral(theta_e, mix, sigma)
    assert closed.shape == (3,)
    np.testing.assert_allclose(closed, numerical, rtol=1e-3)


def test_neighbourhood_integral_is_stable_far_from_the_mixture():
    mix = Mixture([1.0], [np.zeros(7)], [np.eye(7) * 1e-4])
    value = neighbourhood_integral(np.full((1, 7), 1.5), mix, 1e-4)
    assert value[0] == 0.0 or value[0] > 0.0  # underflows to 0, never NaN
    assert np.isfinite(value).all()


def test_neighbourhood_integral_refuses_bad_sigma():
    mix = Mixture([1.0], [np.zeros(2)], [np.eye(2)])
    for sigma in (0.0, -1.0, np.nan):
        with pytest.raises(InputError, match="sigma"):
            neighbourhood_integral(np.zeros((1, 2)), mix, sigma)


def test_new_sample_counts_follows_algorithm_1():
    integral = np.array([0.0, 0.1, 0.2, 10.0])
    # beta |M_M| / |M_E| = 0.5 * 1000 / 4 = 125; 1 / (rho m) = 1 / (1 * 4) = 0.25.
    counts = new_sample_counts(integral, n_manifold=1000, n_experiences=4, beta=0.5, rho=1.0, m=4)
    np.testing.assert_array_equal(counts, [31, 18, 6, 0])  # 31.25, 18.75, 6.25 floored; negative -> 0
    assert counts.dtype == np.int64
    # Twice the experiences: half the samples each (large batches adapt no faster).
    half = new_sample_counts(integral, 1000, 8, 0.5, 1.0, 4)
    np.testing.assert_array_equal(half, [15, 9, 3, 0])


def test_new_sample_counts_refuses_rho_below_beta():
    with pytest.raises(InputError, match="rho .* at least beta"):
        new_sample_counts(np.zeros(3), 1000, 3, beta=2.0, rho=1.0, m=2)
    with pytest.raises(InputError, match="beta"):
        new_sample_counts(np.zeros(3), 1000, 3, beta=0.0, rho=1.0, m=2)
    with pytest.raises(InputError, match="n_experiences"):
        new_sample_counts(np.zeros(3), 1000, 0, beta=1.0, rho=1.0, m=2)
    with pytest.raises(InputError, match="non-negative"):
        new_sample_counts(np.array([-1.0]), 1000, 1, beta=1.0, rho=1.0, m=2)


# ---------------------------------------------------------------- evolve.py: parameters


def test_params_presets_and_validation():
    for name, params in PRESETS.items():
        assert params.validate() is params, name
        assert params.rho >= params.beta
    assert PRESETS["aggressive"].beta > PRESETS["balanced"].beta > PRESETS["conservative"].beta
    assert PRESETS["balanced"] == EvolutionParams()
    assert EvolutionParams().n_samples == 100_000
    with pytest.raises(InputError, match="rho .* at least beta"):
        EvolutionParams(beta=0.5, rho=0.1).validate()
    with pytest.raises(InputError, match="sigma"):
        EvolutionParams(sigma=-0.1).validate()
    with pytest.raises(InputError, match="n_samples"):
        EvolutionParams(n_samples=0).validate()
    assert EvolutionParams().to_dict()["beta"] == EvolutionParams().beta


# ---------------------------------------------------------------- evolve.py: sampling


def test_sample_gaussian_free_stays_inside_limits_and_c_free(checker):
    rng = np.random.default_rng(10)
    # A centre on the joint limits and close to the 'collision' ball: many first draws are rejected.
    center = np.array([0.0, 1.2, 0.8, 1.2, 0.8, np.pi / 2, np.pi / 2])
    assert not checker.in_collision(center[None])[0]
    points = sample_gaussian_free(center, 0.04, 500, rng, checker, LOWER, UPPER)
    assert points.shape == (500, 7)
    assert np.all(points >= LOWER) and np.all(points <= UPPER)
    assert not checker.in_collision(points).any()
    assert checker.calls >= 3  # rejected draws were redrawn in further rounds
    # The samples are spread around the centre as N(center, sigma I) truncated to the limits.
    assert np.all(np.abs(np.median(points, axis=0)[1:5] - center[1:5]) < 0.1)
    assert 0.1 < points[:, 3].std() < 0.25


def test_sample_gaussian_free_gives_up_and_returns_fewer(caplog):
    everything = BallChecker(np.zeros(7), 100.0)  # every configuration collides
    with caplog.at_level(logging.WARNING, logger="gmctl.manifold.evolve"):
        points = sample_gaussian_free(np.zeros(7), 0.01, 50, np.random.default_rng(0), everything)
    assert points.shape == (0, 7)
    assert "drew only 0 of 50" in caplog.text
    assert everything.calls <= 30  # bounded rounds


# ---------------------------------------------------------------- evolve.py: one step and several


def test_evolve_refuses_no_experiences_and_bad_input(checker):
    samples = uniform_free(500, checker, 0)
    params = small_params()
    with pytest.raises(InsufficientDataError, match="no pending experiences"):
        evolve(samples, np.empty((0, 7)), params, np.random.default_rng(0), checker)
    with pytest.raises(InputError, match="outside the joint limits"):
        evolve(samples, np.full((2, 7), 3.0), params, np.random.default_rng(0), checker)
    with pytest.raises(InputError, match="shape"):
        evolve(samples, np.zeros((2, 6)), params, np.random.default_rng(0), checker)
    with pytest.raises(InputError, match="rho"):
        evolve(samples, np.zeros((2, 7)), EvolutionParams(beta=1.0, rho=0.5), np.random.default_rng(0), checker)


def test_evolve_one_step(checker):
    rng = np.random.default_rng(11)
    samples = uniform_free(3000, checker, 1)
    experiences = cluster_experiences(rng)
    params = small_params()
    result = evolve(samples, experiences, params, np.random.default_rng(12), checker)
    assert result.samples.shape == (3000, 7)
    assert result.n_r.shape == (40,) and result.integral.shape == (40,)
    assert result.new_samples == result.n_r.sum() > 0
    assert result.shortfall == 0
    assert result.components == result.mixture.n_components == np.nanargmin(result.bic) + 1
    assert set(result.timings_s) >= {"gmm", "sampling"}
    # Novel experiences on a uniform manifold: every one gets samples, as Eq. 6 says.
    expected = new_sample_counts(result.integral, 3000, 40, params.beta, params.rho, result.components)
    np.testing.assert_array_equal(result.n_r, expected)
    assert (result.n_r > 0).all()
    # The new manifold stays inside the limits and C_free.
    assert np.all(result.samples >= LOWER) and np.all(result.samples <= UPPER)
    assert not checker.in_collision(result.samples).any()
    # It is a subset of old samples united with new ones: old rows appear unchanged.
    old_rows = {row.tobytes() for row in samples}
    kept_old = sum(row.tobytes() in old_rows for row in result.samples)
    assert 3000 - result.new_samples <= kept_old < 3000


def test_evolve_keeps_all_when_the_union_is_small(checker):
    samples = uniform_free(1000, checker, 2)
    experiences = cluster_experiences(np.random.default_rng(3), per_cluster=5)
    result = evolve(samples, experiences, small_params(n_samples=5000), np.random.default_rng(4), checker)
    assert len(result.samples) == 1000 + result.new_samples


def test_evolve_same_seed_same_manifold(checker):
    samples = uniform_free(2000, checker, 5)
    experiences = cluster_experiences(np.random.default_rng(6))
    params = small_params(n_samples=2000)
    a = evolve(samples, experiences, params, np.random.default_rng(99), checker)
    b = evolve(samples, experiences, params, np.random.default_rng(99), checker)
    np.testing.assert_array_equal(a.samples, b.samples)
    np.testing.assert_array_equal(a.n_r, b.n_r)
    c = evolve(samples, experiences, params, np.random.default_rng(100), checker)
    assert not np.array_equal(a.samples, c.samples)


def run_generations(params, n_generations, checker, seed):
    rng = np.random.default_rng(seed)
    samples = uniform_free(params.n_samples, checker, seed)
    history = []
    for _ in range(n_generations):
        experiences = cluster_experiences(rng)
        result = evolve(samples, experiences, params, rng, checker)
        samples = result.samples
        history.append((result, samples))
    return history


def mean_distance_to_experiences(samples):
    return np.linalg.norm(samples[:, None, :] - CENTRES[None], axis=2).min(axis=1).mean()


def near_fraction(samples, radius=0.6):
    return np.mean(np.linalg.norm(samples[:, None, :] - CENTRES[None], axis=2).min(axis=1) < radius)


def test_evolution_moves_towards_experiences_and_new_samples_fall(checker):
    """P.1 over 15 generations at a small N_i: the manifold gathers round the two clusters and
    |S_n| falls as the experiences, drawn afresh from the same clusters, become familiar."""
    params = small_params(n_samples=2000, m_max=5)
    history = run_generations(params, 15, checker, seed=20)
    start = uniform_free(2000, checker, 20)
    distances = [mean_distance_to_experiences(s) for _, s in history]
    near = [near_fraction(s) for _, s in history]
    sizes = np.array([r.new_samples for r, _ in history])
    assert distances[-1] < distances[0] < mean_distance_to_experiences(start)
    assert near[-1] > near[0] > near_fraction(start)
    assert sizes[-3:].mean() < 0.5 * sizes[0]
    # Familiar experiences get few or none at the end: a third or more none, the median under half.
    assert np.mean(history[-1][0].n_r == 0) > 0.3 and np.mean(history[0][0].n_r == 0) == 0
    assert np.median(history[-1][0].n_r) < 0.5 * np.median(history[0][0].n_r)
    for _, samples in history:
        assert not checker.in_collision(samples).any()
        assert np.all(samples >= LOWER) and np.all(samples <= UPPER)


def test_presets_order_the_first_step_by_beta(checker):
    """On the same manifold and experiences a larger beta draws more new samples."""
    samples = uniform_free(2000, checker, 30)
    # 4 experiences keep |M_M| / |M_E| = 500: the slow presets then draw whole samples
    experiences = cluster_experiences(np.random.default_rng(31), per_cluster=2)
    sizes = {
        name: evolve(samples, experiences, PRESETS[name].with_(n_samples=2000, m_max=4, max_fit_samples=None),
                     np.random.default_rng(32), checker).new_samples
        for name in ("aggressive", "balanced", "conservative")
    }
    assert sizes["aggressive"] > sizes["balanced"] > sizes["conservative"] > 0


def test_evolve_reports_a_sampling_shortfall(caplog):
    """Experiences whose whole neighbourhood collides: fewer new samples, reported, no crash."""
    checker = BallChecker(CENTRES[0], 1.0)  # everything near the first cluster 'collides'
    samples = uniform_free(1000, checker, 40)
    experiences = np.tile(CENTRES[0], (3, 1))
    with caplog.at_level(logging.WARNING, logger="gmctl.manifold.evolve"):
        result = evolve(samples, experiences, small_params(n_samples=1000, m_max=2), np.random.default_rng(0), checker)
    assert result.n_r.sum() > 0
    assert result.new_samples + result.shortfall == result.n_r.sum()
    assert result.shortfall > 0 and "could not be found in C_free" in caplog.text
    assert not checker.in_collision(result.samples).any()


# ---------------------------------------------------------------- BIC stable across generations
def evolved_like_manifold(seed=5):
    """A uniform background with two dense clusters, as an evolving manifold looks (1400 points)."""
    rng = np.random.default_rng(seed)
    uniform = rng.uniform(LOWER, UPPER, (800, 7))
    clusters = np.concatenate([rng.normal(c, 0.15, (300, 7)) for c in CENTRES])
    return np.clip(np.concatenate([uniform, clusters]), LOWER, UPPER)


def test_bic_keeps_m_across_generations_em_streams_with_a_warm_start():
    """The issue's experiment: manifold fixed, EM streams of 8 generations. Cold, m jumps; warm-started
    from the parent's mixture, every generation keeps the parent's m."""
    from gmctl.manifold.evolve import em_seed

    X = evolved_like_manifold()
    fits = [fit_gmm_bic(X, m_max=5, seed=em_seed(0, g), max_fit_samples=None, return_choice=True)
            for g in range(1, 9)]
    cold = [mix.n_components for mix, _, _ in fits]
    assert len(set(cold)) > 1  # without the parent, EM's local optima move m
    parent = fits[0][0]
    choices = []
    for g in range(2, 10):
        mix, bic, choice = fit_gmm_bic(X, m_max=5, seed=em_seed(0, g), max_fit_samples=None, warm_start=parent,
                                       return_choice=True)
        assert mix.n_components == choice.chosen_m and choice.parent_m == parent.n_components
        choices.append(choice)
    assert {c.chosen_m for c in choices} == {parent.n_components}
    # the warm start is used: at the parent's m its EM run wins in most generations
    assert sum(parent.n_components in c.warm_started for c in choices) >= 4


@pytest.mark.parametrize("m", [1, 3])
def test_the_bic_from_the_score_is_scikit_learns_bit_for_bit(m):
    """fit_gmm_bic reuses the score its EM run computed (one pass over X less per m)."""
    from sklearn.mixture import GaussianMixture

    from gmctl.manifold.gmm import bic_from_score

    X, _ = known_three_component_sample(600, seed=3)
    gm = GaussianMixture(m, covariance_type="full", random_state=0).fit(X)
    assert bic_from_score(gm.score(X), m, *X.shape) == gm.bic(X)


def test_switching_margin_and_warm_start_shapes():
    from gmctl.manifold.gmm import BicSettings, warm_start_for

    X, _ = known_three_component_sample(2000, seed=9)
    two, _ = fit_gmm_bic(X, m_max=2, seed=0)
    # BIC clearly prefers 3 (the truth) to the parent's 2: m switches despite the margin
    mix, bic, choice = fit_gmm_bic(X, m_max=5, seed=1, warm_start=two, return_choice=True)
    assert choice.parent_m == 2 and choice.chosen_m == choice.best_m == 3 and mix.n_components == 3
    # an absurd margin keeps the parent's m whatever BIC says
    kept, _, choice = fit_gmm_bic(X, m_max=5, seed=1, warm_start=two, return_choice=True,
                                  settings=BicSettings(switch_margin=1e6))
    assert choice.best_m == 3 and kept.n_components == choice.chosen_m == 2
    assert warm_start_for(two, 3).n_components == 3 and warm_start_for(two, 1).n_components == 1
    assert warm_start_for(two, 5) is None
    with pytest.raises(InputError, match="restarts"):
        fit_gmm_bic(X, settings=BicSettings(restarts=0))


def test_local_scan_fits_only_the_parents_neighbours_from_warm_starts():
    """Between full scans BIC tries the parent's m - 1, m, m + 1, each from its warm start alone;
    m moves by one when BIC is clearly better there, and then stays on the same manifold."""
    from gmctl.manifold.gmm import BicSettings

    X = evolved_like_manifold()
    parent, _ = fit_gmm_bic(X, m_max=6, seed=3, max_fit_samples=None)
    p = parent.n_components
    mix, bic, choice = fit_gmm_bic(X, m_max=6, seed=4, max_fit_samples=None, warm_start=parent,
                                   return_choice=True, full_scan=False)
    tried = {m for m in range(1, 7) if np.isfinite(bic[m - 1])}
    assert tried == {m for m in (p - 1, p, p + 1) if 1 <= m <= 6}
    assert not choice.full_scan and set(choice.warm_started) <= tried  # k-means++ competes at p only
    assert {p - 1, p + 1} & tried <= set(choice.warm_started)
    assert mix.n_components == choice.chosen_m
    margin = BicSettings().switch_margin * len(X)
    assert choice.chosen_m == p or bic[p - 1] - bic[choice.chosen_m - 1] > margin
    # generation after generation m walks to where BIC stops improving by the margin, then stays
    path = [p, mix.n_components]
    for seed in range(5, 13):
        mix, _, kept = fit_gmm_bic(X, m_max=6, seed=seed, max_fit_samples=None, warm_start=mix,
                                   return_choice=True, full_scan=False)
        assert abs(kept.chosen_m - path[-1]) <= 1
        path.append(kept.chosen_m)
    assert len(set(path[-4:])) == 1, path
    # without a parent there is nothing to start from: a full scan whatever is asked
    _, bic_cold, choice_cold = fit_gmm_bic(X, m_max=6, seed=4, max_fit_samples=None, return_choice=True,
                                           full_scan=False)
    assert choice_cold.full_scan and np.isfinite(bic_cold).all()
    # which generations scan every m
    settings = BicSettings(full_scan_every=10)
    assert [g for g in range(1, 31) if settings.full_scan(g, has_parent=True)] == [10, 20, 30]
    assert settings.full_scan(3, has_parent=False)
    with pytest.raises(InputError, match="full_scan_every"):
        BicSettings(full_scan_every=0).validate()


# ---------------------------------------------------------------- schedule.py
def test_balanced_random_schedule_draws_n_r_and_n_b_per_generation():
    from gmctl.manifold.schedule import SCHEDULES, DreamSchedule, experiences_to_wait_for

    counts = np.array([experiences_to_wait_for(0, g, "balanced-random") for g in range(1, 401)])
    assert counts.shape == (400, 2) and counts.min() == 10 and counts.max() == 30
    assert abs(counts.mean() - 20) < 1.0 and len(np.unique(counts.sum(axis=1))) > 20
    # the same seed and generation give the same counts; another seed other ones
    np.testing.assert_array_equal(experiences_to_wait_for(0, 7, "balanced-random"), counts[6])
    other = np.array([experiences_to_wait_for(1, g, "balanced-random") for g in range(1, 401)])
    assert not np.array_equal(other, counts)
    for name in ("balanced", "aggressive", "conservative"):
        assert experiences_to_wait_for(5, 3, name).tolist() == [20, 20]
    assert set(SCHEDULES) == set(PRESETS)
    with pytest.raises(InputError, match="unknown preset"):
        experiences_to_wait_for(0, 1, "fast")
    with pytest.raises(InputError, match="generation"):
        experiences_to_wait_for(0, 0)
    with pytest.raises(InputError, match="at least low"):
        experiences_to_wait_for(0, 1, DreamSchedule(30, 10))
