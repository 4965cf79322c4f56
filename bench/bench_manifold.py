"""Benchmark and calibration of the manifold evolution (Alg. 1 and 2).

``run()`` times one dreaming step at N_i = 10^5 with 40 experiences (GMM/BIC
and sampling separately), checks that BIC picks the same m on the 2*10^4
subsample as on the full set for a known mixture, and runs the short
multi-generation simulation the defaults were chosen with
(docs/manifold-defaults.md). ``simulate`` is reusable:
``python -c "from bench.bench_manifold import simulate; ..."``.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from bench.util import figure
from gmctl.manifold.stability import StabilityCriterion, first_stable

#: Two clusters of experiences, as grasps on two objects: a parallel grasp (knuckle 0, fingers
#: closing) and a wide round grasp (knuckle pi/3, proximals opened). Both lie in C_free of the
#: project's SDH model (85 % and 96 % of N(centre, 0.15^2 I) is free). Joint order: JOINT_NAMES.
CLUSTER_CENTRES = np.array(
    [
        [0.0, 0.3, 0.6, 0.3, 0.6, 0.3, 0.6],
        [np.pi / 3, -0.3, 0.6, -0.3, 0.6, -0.3, 0.6],
    ]
)
#: Spread (rad, standard deviation per joint) of the experiences within one cluster.
CLUSTER_STD = 0.15
#: A manifold sample within this distance (rad, Euclidean in 7-D) of a cluster centre counts as "in" it.
CLUSTER_RADIUS = 0.6


class BallChecker:
    """A stand-in for SelfCollisionChecker: configurations inside a joint-space ball collide."""

    def __init__(self, center: Any, radius: Any) -> None:
        self.center = np.asarray(center, dtype=float)
        self.radius = float(radius)

    def in_collision(self, joints: Any) -> Any:
        return np.linalg.norm(np.asarray(joints) - self.center, axis=1) < self.radius


def fake_checker() -> Any:
    """The ball checker used when the real one is missing: fingers curled hard inwards collide."""
    return BallChecker([0.8, 1.4, 1.4, 1.4, 1.4, 1.4, 1.4], 1.0)


def get_checker() -> Any:
    """The real SelfCollisionChecker and sample_free if importable, else the fake and a uniform sampler."""
    from gmctl.hand.model import LOWER, UPPER

    try:
        from gmctl.hand.collision import SelfCollisionChecker, sample_free

        checker = SelfCollisionChecker()
        return checker, (lambda n, seed: sample_free(n, seed=seed, checker=checker)), "real"
    except Exception as exc:  # the hand module may not exist yet
        print(f"   note: using a fake ball checker ({type(exc).__name__}: {exc})", flush=True)
        checker = fake_checker()

        def uniform_free(n: Any, seed: Any) -> Any:
            rng = np.random.default_rng(seed)
            out = np.empty((0, 7))
            while len(out) < n:
                draw = rng.uniform(LOWER, UPPER, (2 * n, 7))
                out = np.concatenate([out, draw[~checker.in_collision(draw)]])
            return out[:n]

        return checker, uniform_free, "fake"


def draw_experiences(rng: Any, per_cluster: int = 20, checker: Any = None, centres: Any = CLUSTER_CENTRES, std: Any = CLUSTER_STD) -> Any:
    """Experiences in clusters: per_cluster draws of N(centre, std^2 I) inside limits and C_free.

    Returns
    -------
    ndarray, shape (len(centres) * per_cluster, 7)
    """
    from gmctl.hand.model import LOWER, UPPER

    out = []
    for centre in centres:
        got = np.empty((0, 7))
        while len(got) < per_cluster:
            draw = np.clip(rng.normal(centre, std, (2 * per_cluster, 7)), LOWER, UPPER)
            if checker is not None:
                draw = draw[~checker.in_collision(draw)]
            got = np.concatenate([got, draw])
        out.append(got[:per_cluster])
    return np.concatenate(out)


def fraction_near(samples: Any, centres: Any = CLUSTER_CENTRES, radius: Any = CLUSTER_RADIUS) -> Any:
    """Fraction of the samples within ``radius`` of any centre."""
    dist = np.linalg.norm(samples[:, None, :] - centres[None, :, :], axis=2).min(axis=1)
    return float(np.mean(dist < radius))


def simulate(params: Any, n_generations: Any, initial: Any, checker: Any, seed: int = 0, per_cluster: int = 20, log: Any = None) -> Any:
    """Run Alg. 1 for several generations with experiences drawn afresh from the two clusters.

    Parameters
    ----------
    params : EvolutionParams
    n_generations : int
    initial : ndarray, shape (N, 7)
        The bootstrap manifold (uniform in C_free).
    checker : object with ``in_collision``
    seed : int
    per_cluster : int
        Experiences per cluster per generation (|M_E| = 2 * per_cluster).
    log : callable or None
        Called with each generation's row dict.

    Returns
    -------
    rows : list of dict
        Per generation: ``generation``, ``m``, ``new_samples``, ``n_r_median``, ``n_r_max``,
        ``zero_fraction`` (experiences with N_r = 0), ``near_fraction`` (of the new manifold),
        ``gmm_s``, ``sampling_s``.
    samples : ndarray, shape (N_i, 7)
        The last manifold.
    """
    from gmctl.manifold.evolve import evolve

    rng = np.random.default_rng(seed)
    samples = initial
    rows = []
    for generation in range(1, n_generations + 1):
        experiences = draw_experiences(rng, per_cluster, checker)
        result = evolve(samples, experiences, params, rng, checker)
        samples = result.samples
        row = {
            "generation": generation,
            "m": result.components,
            "new_samples": result.new_samples,
            "n_r_median": float(np.median(result.n_r)),
            "n_r_max": int(result.n_r.max()),
            "zero_fraction": float(np.mean(result.n_r == 0)),
            "near_fraction": fraction_near(samples),
            "gmm_s": result.timings_s["gmm"],
            "sampling_s": result.timings_s["sampling"],
        }
        rows.append(row)
        if log is not None:
            log(row)
    return rows, samples


#: Feedback simulation (the paper's loop: the planner's grasps come back as experiences).
#: Candidate grasps the planner weighs per experience: it takes the one the manifold reaches best.
FEEDBACK_CANDIDATES = 8
#: Share of the joint-space gap between the target grasp and the manifold's nearest sample that
#: post-optimisation leaves (the redundant directions keep the manifold's values).
POSTOPT_KEEP = 0.5
#: Generations of the feedback calibration, manifold size and experiences per cluster there.
FEEDBACK_GENERATIONS = 120
FEEDBACK_SAMPLES = 5000
FEEDBACK_PER_CLUSTER = 10


def draw_feedback_experiences(samples: Any, rng: Any, per_cluster: Any, checker: Any, centres: Any = CLUSTER_CENTRES, std: Any = CLUSTER_STD,
                              candidates: Any = FEEDBACK_CANDIDATES, keep: Any = POSTOPT_KEEP) -> Any:
    """Experiences that come from the manifold's own neighbourhoods, as the planner's grasps do.

    For each experience, ``candidates`` target grasps t ~ N(centre, std^2 I) (the object's
    grasps) are weighed by how close the manifold comes to them (the nearest sample x, what
    R would predict); the closest wins (Gamma's R term), and post-optimisation moves x towards
    t, leaving ``keep`` of the gap: e = t + keep (x - t). Kept inside the limits and C_free.

    Parameters
    ----------
    samples : ndarray, shape (N, 7)
        The current manifold.

    Returns
    -------
    ndarray, shape (len(centres) * per_cluster, 7)
    """
    from scipy.spatial import cKDTree

    from gmctl.hand.model import LOWER, UPPER

    tree = cKDTree(samples)
    out = []
    for centre in centres:
        got = np.empty((0, 7))
        while len(got) < per_cluster:
            k = 2 * per_cluster
            targets = np.clip(rng.normal(centre, std, (k, candidates, 7)), LOWER, UPPER)
            distance, index = tree.query(targets.reshape(-1, 7))
            distance = distance.reshape(k, candidates)
            best = np.argmin(distance, axis=1)
            target = targets[np.arange(k), best]
            nearest = samples[index.reshape(k, candidates)[np.arange(k), best]]
            draw = np.clip(target + keep * (nearest - target), LOWER, UPPER)
            if checker is not None:
                draw = draw[~checker.in_collision(draw)]
            got = np.concatenate([got, draw])
        out.append(got[:per_cluster])
    return np.concatenate(out)


def simulate_feedback(params: Any, n_generations: Any, initial: Any, checker: Any, seed: int = 0, per_cluster: Any = FEEDBACK_PER_CLUSTER,
                      log: Any = None, schedule: Any = None, scale: float = 1.0, bic_settings: Any = None) -> Any:
    """Alg. 1 over generations as ``gmctl dream`` runs it, experiences fed back from the manifold.

    Like :func:`simulate`, but each generation's experiences come from
    :func:`draw_feedback_experiences` on the current manifold, EM is warm-started from the
    previous generation's mixture and seeded per generation (``em_seed``), as in the store.

    ``schedule`` (a ``gmctl.manifold.schedule`` preset name or DreamSchedule) draws each
    generation's experiences per cluster from ``experiences_to_wait_for`` instead, multiplied by
    ``scale`` (rounded, at least 1), so |M_M| / |M_E| can match the store's at a smaller N_i.
    ``bic_settings`` (``gmctl.manifold.gmm.BicSettings``) can trade EM restarts for speed.

    Returns
    -------
    rows : list of dict
        As :func:`simulate`, plus ``best_m`` and ``experiences``.
    samples : ndarray, shape (N_i, 7)
    """
    from gmctl.manifold.evolve import em_seed, evolve
    from gmctl.manifold.schedule import experiences_to_wait_for

    rng = np.random.default_rng(seed)
    samples, mixture = initial, None
    rows = []
    for generation in range(1, n_generations + 1):
        if schedule is None:
            experiences = draw_feedback_experiences(samples, rng, per_cluster, checker)
        else:
            counts = experiences_to_wait_for(seed, generation, schedule)
            experiences = np.concatenate([
                draw_feedback_experiences(samples, rng, max(1, int(round(scale * k))), checker, centres=c[None])
                for k, c in zip(counts, CLUSTER_CENTRES, strict=True)])
        result = evolve(samples, experiences, params, rng, checker, warm_start=mixture,
                        gmm_seed=em_seed(seed, generation), bic_settings=bic_settings)
        samples, mixture = result.samples, result.mixture
        row = {
            "generation": generation,
            "m": result.components,
            "best_m": result.bic_choice.best_m,
            "experiences": len(experiences),
            "new_samples": result.new_samples,
            "n_r_median": float(np.median(result.n_r)),
            "n_r_max": int(result.n_r.max()),
            "zero_fraction": float(np.mean(result.n_r == 0)),
            "near_fraction": fraction_near(samples),
            "gmm_s": result.timings_s["gmm"],
            "sampling_s": result.timings_s["sampling"],
        }
        rows.append(row)
        if log is not None:
            log(row)
    return rows, samples


#: The stability criterion of the calibration is the one evolve and the report use.
STABLE_WINDOW = StabilityCriterion().window
STABLE_FRACTION = StabilityCriterion().fraction


def stable_generation(sizes: Any, fraction: Any = STABLE_FRACTION, window: Any = STABLE_WINDOW) -> Any:
    """The first generation from which the evolution counts as stable (None: not within the run).

    :func:`gmctl.manifold.stability.first_stable` of |S_n| of generations 1 .. n.
    """
    return first_stable(sizes, StabilityCriterion(window=window, fraction=fraction))


def plot_curve(rows: Any, path: Any, title: Any, stable_at: Any = None) -> Any:
    """|S_n| over generations with its 5-generation mean, the threshold and the stable generation (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import MaxNLocator

    generations = np.array([r["generation"] for r in rows])
    sizes = np.array([r["new_samples"] for r in rows], dtype=float)
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(7, 5), sharex=True, height_ratios=(3, 1))
    top.plot(generations, sizes, ".-", lw=0.8, ms=3, color="tab:blue", label="|S_n| (new samples)")
    if sizes.size >= STABLE_WINDOW:
        means = np.convolve(sizes, np.ones(STABLE_WINDOW) / STABLE_WINDOW, mode="valid")
        top.plot(generations[: means.size] + (STABLE_WINDOW - 1) / 2, means, color="tab:orange",
                 label=f"{STABLE_WINDOW}-generation mean")
    top.axhline(STABLE_FRACTION * sizes[:STABLE_WINDOW].mean(), color="grey", ls="--", lw=0.8,
                label=f"{STABLE_FRACTION:g} x mean of generations 1-{STABLE_WINDOW}")
    if stable_at is not None:
        top.axvline(stable_at, color="tab:green", lw=1.0, label=f"stable from generation {stable_at}")
    top.set_ylabel("|S_n| per generation")
    top.set_title(title, fontsize=10)
    top.legend(fontsize=8, loc="upper right", ncol=2)
    top.set_ylim(0, 1.4 * sizes.max())  # head room: the legend stays clear of the curve
    bottom.step(generations, [r["m"] for r in rows], where="mid", color="tab:purple")
    bottom.set_ylabel("GMM m")
    bottom.set_xlabel("generation")
    bottom.xaxis.set_major_locator(MaxNLocator(integer=True))
    bottom.yaxis.set_major_locator(MaxNLocator(integer=True))
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


#: The calibration of the presets (docs/manifold-defaults.md): N_i = 10^4 with |M_E| = 4
#: (2 per cluster; balanced-random: n_r + n_b drawn from [10, 30] and scaled by 0.1) keeps
#: |M_M| / |M_E| = 2500 as at N_i = 10^5 with 40 experiences, so each N_r is the store's.
CALIBRATION_SAMPLES = 10_000
CALIBRATION_SCALE = 0.1
CALIBRATION_GENERATIONS = 100


def calibrate(out_dir: Any, presets: Any = ("aggressive", "balanced", "balanced-random", "conservative"),
              generations: Any = CALIBRATION_GENERATIONS, seed: int = 3, log: Any = print) -> Any:
    """Run the feedback simulation for each preset; write its rows (JSON) and curve (PNG).

    EM: a quarter of the manifold (as 2*10^4 of 10^5), one k-means++ start per m beside the warm
    start (for speed; the store uses two). About 5-10 s a generation per preset.

    Returns
    -------
    dict
        Per preset: ``rows`` and :func:`summarise_feedback` figures.
    """
    from pathlib import Path

    from gmctl.manifold.evolve import PRESETS
    from gmctl.manifold.gmm import BicSettings

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    checker, sample_free, _ = get_checker()
    initial = sample_free(CALIBRATION_SAMPLES, 2)
    results = {}
    for name in presets:
        params = PRESETS[name].with_(n_samples=CALIBRATION_SAMPLES, max_fit_samples=CALIBRATION_SAMPLES // 4)
        schedule = "balanced-random" if name == "balanced-random" else "balanced"
        rows, _ = simulate_feedback(params, generations, initial, checker, seed=seed, schedule=schedule,
                                    scale=CALIBRATION_SCALE, bic_settings=BicSettings(restarts=1))
        results[name] = finish_calibration(name, params, rows, out_dir)
        log(name, results[name]["summary"])
    return results


def finish_calibration(name: Any, params: Any, rows: Any, out_dir: Any) -> Any:
    """Write one preset's rows and curve; return ``{"rows", "summary"}``."""
    import json
    from pathlib import Path

    summary = summarise_feedback(rows)
    (Path(out_dir) / f"calibration-{name}.json").write_text(json.dumps({"preset": name, "beta": params.beta,
                                                                        "rho": params.rho, "sigma": params.sigma,
                                                                        "rows": rows}))
    title = (f"{name}: beta {params.beta:g}, rho {params.rho:g}, sigma {params.sigma:g}\n"
             f"feedback simulation, N_i = {params.n_samples}, |M_M| / |M_E| = 2500 as at 10^5 and 40")
    plot_curve(rows, Path(out_dir) / f"manifold-{name}.png", title, summary["stable_at"])
    return {"rows": rows, "summary": summary}


def summarise_feedback(rows: Any) -> Any:
    """Figures of a :func:`simulate_feedback` run: window means, stable generation, m, concentration."""
    sizes = np.array([r["new_samples"] for r in rows], dtype=float)
    window = STABLE_WINDOW
    return {
        "first_window_mean": float(sizes[:window].mean()),
        "last_window_mean": float(sizes[-window:].mean()),
        "ratio": float(sizes[-window:].mean() / max(sizes[:window].mean(), 1.0)),
        "stable_at": stable_generation(sizes),
        "m_changes": int(np.sum(np.diff([r["m"] for r in rows]) != 0)),
        "m_last": rows[-1]["m"],
        "near_last": rows[-1]["near_fraction"],
        "zero_last10": float(np.mean([r["zero_fraction"] for r in rows[-10:]])),
        "n_r_median_first": rows[0]["n_r_median"],
    }


def _bic_subsample_check() -> Any:
    """m chosen on a 2*10^4 subsample vs on all 10^5 points of a known 3-component 7-D mixture."""
    from gmctl.manifold.gmm import fit_gmm_bic

    rng = np.random.default_rng(7)
    means = rng.uniform(-1.0, 1.0, (3, 7))
    points = np.concatenate([rng.normal(mu, 0.15, (n, 7)) for mu, n in zip(means, (50_000, 30_000, 20_000), strict=True)])
    sub, _ = fit_gmm_bic(points, m_max=6, seed=1)
    full, _ = fit_gmm_bic(points, m_max=6, seed=1, max_fit_samples=None)
    return sub.n_components, full.n_components


def run() -> None:
    from gmctl.manifold.evolve import PRESETS, evolve

    checker, sample_free, kind = get_checker()
    n_i = 100_000
    start = time.perf_counter()
    initial = sample_free(n_i, 0)
    figure(f"bootstrap: {n_i} uniform C_free samples ({kind} checker)", time.perf_counter() - start, "s")

    params = PRESETS["balanced"]
    rng = np.random.default_rng(1)
    experiences = draw_experiences(rng, 20, checker)
    result = evolve(initial, experiences, params, rng, checker)
    total = result.timings_s["gmm"] + result.timings_s["sampling"] + result.timings_s["resample"]
    figure("dream step N_i=1e5, 40 exp: GMM/BIC + Eq. 6", result.timings_s["gmm"], "s")
    figure("dream step N_i=1e5, 40 exp: Gaussian sampling", result.timings_s["sampling"], "s")
    figure("dream step N_i=1e5, 40 exp: total (no forest)", total, "s", "< 30 s")
    figure("  components m chosen on the uniform manifold", result.components, "")
    figure("  |S_n| first generation (balanced)", result.new_samples, "samples")
    figure("  N_r median per novel experience (balanced)", float(np.median(result.n_r)), "samples", "hundreds")

    sub_m, full_m = _bic_subsample_check()
    figure("BIC m, known 3-comp mixture, 2e4 subsample", sub_m, "", "3")
    figure("BIC m, known 3-comp mixture, all 1e5", full_m, "", "3")

    # A short stretch of the calibration (docs/manifold-defaults.md; calibrate() runs all 100
    # generations of every preset and draws the curves): balanced, feedback experiences,
    # |M_M| / |M_E| = 2500 as at 10^5 with 40, so multiply |S_n| by 10 for 10^5.
    from gmctl.manifold.gmm import BicSettings

    initial = sample_free(CALIBRATION_SAMPLES, 2)
    params = PRESETS["balanced"].with_(n_samples=CALIBRATION_SAMPLES, max_fit_samples=CALIBRATION_SAMPLES // 4)
    start = time.perf_counter()
    rows, _ = simulate_feedback(params, N_GENERATIONS, initial, checker, seed=3, schedule="balanced",
                                scale=CALIBRATION_SCALE, bic_settings=BicSettings(restarts=1))
    summary = summarise_feedback(rows)
    figure(f"balanced feedback simulation, {N_GENERATIONS} gens at 1e4", time.perf_counter() - start, "s")
    figure("  |S_n| mean of gens 1-5 (x10 for 1e5)", summary["first_window_mean"], "samples per 1e4")
    figure(f"  |S_n| mean of gens {N_GENERATIONS - 4}-{N_GENERATIONS}", summary["last_window_mean"],
           "samples per 1e4", "falls slowly: stable from ~60")
    figure("  changes of m", summary["m_changes"], "")


#: Generations of the calibration stretch run in ``run()``.
N_GENERATIONS = 20


#: A third kind of grasp, unlike both clusters: knuckle wide, proximals opened far (a big disk, as P.3).
NOVEL_CENTRE = np.array([1.5, -1.0, 1.0, -1.0, 1.0, -1.0, 1.0])


def novel_versus_familiar(samples: Any, params: Any, checker: Any, seed: Any) -> Any:
    """Median N_r (Eq. 6) for 38 experiences from the two clusters and 2 from a new kind of grasp.

    Parameters
    ----------
    samples : ndarray, shape (N, 7)
        An evolved manifold.

    Returns
    -------
    familiar, novel : float
    """
    from gmctl.manifold.gmm import fit_gmm_bic
    from gmctl.manifold.novelty import neighbourhood_integral, new_sample_counts

    rng = np.random.default_rng(seed)
    familiar = draw_experiences(rng, 19, checker)
    novel = draw_experiences(rng, 2, checker, centres=NOVEL_CENTRE[None], std=0.05)
    experiences = np.concatenate([familiar, novel])
    mixture, _ = fit_gmm_bic(samples, m_max=params.m_max, seed=seed, max_fit_samples=params.max_fit_samples)
    integral = neighbourhood_integral(experiences, mixture, params.sigma)
    n_r = new_sample_counts(integral, len(samples), len(experiences), params.beta, params.rho, mixture.n_components)
    return float(np.median(n_r[:-2])), float(np.median(n_r[-2:]))


def summarise(rows: Any) -> Any:
    """Key figures of a ``simulate`` run: first |S_n|, mean of the last 3, their ratio, etc."""
    sizes = np.array([r["new_samples"] for r in rows], dtype=float)
    halved = np.flatnonzero(sizes <= sizes[0] / 2)
    return {
        "first": sizes[0],
        "last3": float(sizes[-3:].mean()),
        "ratio": float(sizes[-3:].mean() / max(sizes[0], 1.0)),
        "halved_at": int(halved[0]) + 1 if halved.size else float("nan"),
        "zero_last": rows[-1]["zero_fraction"],
        "near_last": rows[-1]["near_fraction"],
        "m": [r["m"] for r in rows],
        "sizes": sizes.astype(int).tolist(),
    }

if __name__ == "__main__":
    run()
