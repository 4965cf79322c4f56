"""Shared fixtures: run the real CLI entry point in-process."""

from __future__ import annotations

import pytest
from helpers import run_cli


@pytest.fixture(scope="session")
def samples():
    """3000 uniform collision-free configurations (a small generation 0)."""
    from gmctl.hand.collision import sample_free

    return sample_free(3000, seed=5)


@pytest.fixture(scope="session")
def forest(samples):
    """The forest R trained on ``samples`` (the paper's settings), its reach standardised as a
    generation's is (gmctl.heuristic.scaling; the default alpha assumes it)."""
    from gmctl.heuristic.scaling import standardised
    from gmctl.heuristic.training import train_forest

    return standardised(train_forest(samples, seed=0), samples)


@pytest.fixture(scope="session")
def box():
    from gmctl.objects import load_object

    return load_object("box")


@pytest.fixture(scope="session")
def box_tree(box):
    """The HFTS of the box with the default parameters."""
    from gmctl.planner.hfts import build_hierarchy

    return build_hierarchy(box)


#: Dream settings of the small test stores: 3000 samples, a 3-tree forest of depth 6.
SMALL_DREAM = ["--samples", "3000", "--trees", "3", "--depth", "6"]


@pytest.fixture(scope="session")
def small_store_template(tmp_path_factory):
    """A store bootstrapped once by ``gmctl dream`` with ``SMALL_DREAM`` (seed 0); copy it, never
    write to it (``helpers.copy_small_store``)."""
    path = tmp_path_factory.mktemp("template") / "store"
    result = run_cli(["dream", "--store", path, *SMALL_DREAM, "--json"])
    assert result.exit_code == 0, result.stderr
    return path


@pytest.fixture
def cli():
    """The CLI runner: ``cli(["hand", "--json"])`` -> CliResult."""
    return run_cli
