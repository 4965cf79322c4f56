"""``gmctl train``: train R* on every experience (Sec. III-D)."""

from __future__ import annotations

from pathlib import Path

import click

from gmctl.cli.common import emit, hooks, info, json_option, seed_option, store_option, wait_option


@click.command("train")
@store_option
@seed_option
@click.option("--min-experiences", type=click.IntRange(min=1), default=None,
              help="Fewest experiences with a known r to train on (default 100).")
@wait_option
@json_option
def command(store_dir: Path, seed: int, min_experiences: int | None, wait_s: float, as_json: bool) -> None:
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
    from gmctl.workflow.train import train_store_rstar

    record = train_store_rstar(store_dir, seed, min_experiences, wait_s, hooks())
    if as_json:
        emit(record)
    else:
        info(f"gmctl train: R* trained on {record['experiences']} experiences "
             f"({', '.join(record['objects'])}) -> {record['path']}")
