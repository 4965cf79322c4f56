"""``gmctl dream``: evolve the grasping manifold from the pending experiences (Alg. 1)."""

from __future__ import annotations

from pathlib import Path

import click

from gmctl.cli.common import (
    FiniteFloat,
    emit,
    hooks,
    info,
    json_option,
    seed_option,
    store_option,
    wait_option,
)
from gmctl.errors import InputError
from gmctl.manifold.schedule import SCHEDULES


@click.command("dream")
@store_option
@seed_option
@click.option("--preset", type=click.Choice(sorted(SCHEDULES)), default="balanced", show_default=True,
              help="Evolution speed preset of the paper (Sec. IV-A, Fig. 4); balanced-random dreams only "
                   "after n_r + n_b experiences, each drawn from [10, 30] per generation.")
@click.option("--beta", type=FiniteFloat(low=0, low_open=True), default=None, help="Evolution speed beta (overrides the preset).")
@click.option("--rho", type=FiniteFloat(low=0, low_open=True), default=None, help="Relaxation rho >= beta (overrides the preset).")
@click.option("--sigma", type=FiniteFloat(low=0, low_open=True), default=None,
              help="Variance (rad^2) of the neighbourhood Gaussian N(Theta_E, sigma I).")
@click.option("--samples", "n_samples", type=click.IntRange(100, 10**7), default=None,
              help="N_i, manifold samples per generation (default 100000).")
@click.option("--m-max", type=click.IntRange(1, 64), default=None,
              help="Largest number of GMM components tried by BIC.")
@click.option("--trees", type=click.IntRange(1, 1000), default=10, show_default=True, help="Forest size T.")
@click.option("--depth", type=click.IntRange(1, 40), default=10, show_default=True, help="Tree depth.")
@wait_option
@json_option
def command(store_dir: Path, seed: int, preset: str, beta: float | None, rho: float | None, sigma: float | None,
            n_samples: int | None, m_max: int | None, trees: int, depth: int, wait_s: float, as_json: bool) -> None:
    """Evolve the grasping manifold from the pending experiences (for cron).

    On an empty store it bootstraps generation 0 (N_i uniform collision-free
    configurations and the forest R trained on them). Otherwise it fits a GMM
    to the manifold (BIC), draws new samples around each novel experience
    (Eq. 6), resamples N_i, retrains R and writes the next generation as its own
    file. With no pending experiences it writes nothing and exits 0.

    \b
    Example:
      gmctl plan --object box -n 40 | gmctl execute
      gmctl dream --json
      # crontab: */30 * * * *  cd /data && gmctl dream --wait 60
    """
    from gmctl.workflow.dream import DreamSettings, dream_store

    changes = {k: v for k, v in {"beta": beta, "rho": rho, "sigma": sigma, "n_samples": n_samples,
                                 "m_max": m_max}.items() if v is not None}
    settings = DreamSettings(preset=preset, changes=tuple(changes.items()), trees=trees, depth=depth, seed=seed,
                             wait_s=wait_s)
    try:
        settings.params()
    except InputError as exc:  # e.g. rho below beta: a wrong command line (exit 2), not bad input
        raise click.UsageError(str(exc)) from None
    result = dream_store(store_dir, settings, hooks(prefix="gmctl dream: "))
    summary = result.summary
    if summary is None:
        info(f"gmctl dream: {result.reason}; nothing written")
    if as_json:
        emit(result.record)
    elif summary is not None:
        what = "bootstrapped" if summary.bootstrapped else "evolved"
        info(f"gmctl dream: {what} generation {summary.generation}: {summary.samples} samples, "
             f"|S_n| = {summary.new_samples}, {summary.components} GMM components, "
             f"{summary.experiences} experiences; holdout error {summary.holdout_error_m * 1000:.2f} mm "
             f"(kd-tree {summary.kdtree_holdout_error_m * 1000:.2f} mm)")
