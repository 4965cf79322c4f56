"""``gmctl train``: train R* on every experience (Sec. III-D)."""

from __future__ import annotations

import click

from gmctl.cli.common import emit, info, json_option, seed_option, status, store_option, wait_option


@click.command("train")
@store_option
@seed_option
@click.option("--min-experiences", type=click.IntRange(min=1), default=None,
              help="Fewest experiences with a known r to train on (default 100).")
@wait_option
@json_option
def command(store_dir, seed, min_experiences, wait_s, as_json):
    """Train R*, the heuristic that also predicts quality, on all experiences.

    R* maps (grasp code, r) to a hand configuration and its posterior; with
    `gmctl plan --heuristic rstar` the planner maximises that posterior alone,
    without computing Q. Saved as a new version in STORE/rstar/ with the
    experience batches it saw.

    \b
    Example:
      gmctl train --json
      gmctl plan --object box -n 5 --heuristic rstar
    """
    from gmctl.heuristic.rstar import MIN_EXPERIENCES, train_rstar
    from gmctl.store import Store

    store = Store(store_dir)
    with store.lock(timeout=wait_s):
        batches = store.experience_batches()
        experiences = store.load_experiences(batches)
        latest = store.latest_generation()
        generation = latest.index if latest is not None else -1
        with status(f"training R* on {len(experiences)} experiences"):
            model = train_rstar(experiences, seed=seed, generation=generation,
                                min_experiences=min_experiences or MIN_EXPERIENCES)
        path = store.write_rstar(model.forest.to_arrays(), model.meta, batches)
    record = {"schema": "gmctl.train/1", "path": str(path), "experiences": model.meta["experiences"],
              "objects": model.meta["objects"], "generation": generation, "seed": seed,
              "batches": len(batches)}
    if as_json:
        emit(record)
    else:
        info(f"gmctl train: R* trained on {record['experiences']} experiences "
             f"({', '.join(record['objects'])}) -> {path}")
