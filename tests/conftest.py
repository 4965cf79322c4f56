"""Shared fixtures: run the real CLI entry point in-process."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import TYPE_CHECKING, Callable, Iterator

import pytest
from helpers import CliResult, default_hierarchy, run_cli, session_folder, shared_folder

if TYPE_CHECKING:   # for the annotations only: the fixtures import gmctl when first used
    import numpy as np

    from gmctl.heuristic.forest import ProbabilisticForest
    from gmctl.heuristic.scaling import StandardisedReach
    from gmctl.objects import GraspObject
    from gmctl.planner.hfts import Hierarchy
    from gmctl.sim.decompose import ConvexParts
    from gmctl.store import Store

#: Modules whose tests take longest (make paper-quick end to end, the pty pipelines, the jug's
#: decomposition, the wheel in a fresh venv, the manifold's experiments, the evolution loop,
#: evaluations, regions, dreams), ranked by their CPU time, run first: under ``pytest -n 2`` (make
#: test, whose --no-loadscope-reorder keeps this order) the other worker meanwhile takes the many
#: short modules, instead of one long module starting last while the other worker idles.
#: test_decompose.py early: it decomposes the jug for the whole session (``jug_parts_store``),
#: which test_cli_support.py would otherwise wait for; and before test_terminal.py, whose first
#: plans need box's hierarchy and Q1 table: by then test_paper.py's first generation has put them
#: in the session's cache (``shared_cache``), instead of both workers computing them at once.
LONGEST_FIRST = ("test_paper.py", "test_decompose.py", "test_terminal.py", "test_packaging.py", "test_manifold.py",
                 "test_evolve.py", "test_evaluate.py", "test_region.py", "test_dream.py", "test_search.py",
                 "test_plan.py")


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Longest modules first (a stable sort: the order within each module is kept)."""
    rank = {name: k for k, name in enumerate(LONGEST_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))


@pytest.fixture(scope="session", autouse=True)
def shared_cache(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Path]:
    """One ``GMCTL_CACHE`` for the session's stores, workers and the gmctl processes they start:
    each object's hierarchy and Q1 tables are computed once per session, as a user's stores
    share them (tests of a store's own cache unset it)."""
    folder = session_folder(tmp_path_factory) / "gmctl-cache"
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("GMCTL_CACHE", str(folder))
        yield folder


@pytest.fixture(scope="session")
def samples() -> np.ndarray:
    """3000 uniform collision-free configurations (a small generation 0)."""
    from gmctl.hand.collision import sample_free

    return sample_free(3000, seed=5)


@pytest.fixture(scope="session")
def forest(samples: np.ndarray) -> StandardisedReach:
    """The forest R trained on ``samples`` (the paper's settings), its reach standardised as a
    generation's is (gmctl.heuristic.scaling; the default alpha assumes it)."""
    from gmctl.heuristic.scaling import standardised
    from gmctl.heuristic.training import train_forest

    return standardised(train_forest(samples, seed=0), samples)


@pytest.fixture(scope="session")
def synthetic_rstar(samples: np.ndarray) -> ProbabilisticForest:
    """A forest on (code, r) inputs, as R* is (Sec. III-D), with a synthetic r for ``samples``: a
    small forest that often proposes contacts that fail."""
    import numpy as np

    from gmctl.grasp.code import contact_radius, grasp_code
    from gmctl.hand.kinematics import forward_kinematics
    from gmctl.heuristic.forest import ProbabilisticForest

    tips, pads = forward_kinematics(samples)
    X = np.hstack([grasp_code(tips, pads), contact_radius(tips, np.zeros(3))[:, None] * 0.2])
    return ProbabilisticForest(n_trees=4, max_depth=6, random_state=0).fit(X, samples)


@pytest.fixture(scope="session")
def box() -> GraspObject:
    from gmctl.objects import load_object

    return load_object("box")


@pytest.fixture(scope="session")
def hierarchy_store(tmp_path_factory: pytest.TempPathFactory, shared_cache: Path) -> Store:
    """A store for the session's hierarchies with the default parameters, as a plan takes them:
    from the shared cache when a worker or a gmctl command built them first, else built (0.6-0.9 s
    each) and put there for the others."""
    from gmctl.store import Store

    return Store(tmp_path_factory.mktemp("hierarchies") / "store")


@pytest.fixture(scope="session")
def box_tree(box: GraspObject, hierarchy_store: Store) -> Hierarchy:
    """The HFTS of the box with the default parameters."""
    return default_hierarchy(box, hierarchy_store)


@pytest.fixture(scope="session")
def jug_parts_store(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A store whose cache holds the jug's convex parts (CoACD, default settings), decomposed once
    per test session: under ``pytest -n 2`` the first worker to ask decomposes the jug (10-20 s)
    into this store, which both workers share; the other reads the parts from its cache."""
    from gmctl.objects import load_object
    from gmctl.sim.decompose import convex_parts
    from gmctl.store import Store

    with shared_folder(tmp_path_factory, "decompositions") as folder:
        convex_parts(load_object("jug"), cache=Store(folder / "store"))
    return folder / "store"


@pytest.fixture
def jug_parts(jug_parts_store: Path) -> ConvexParts:
    """The jug's convex parts (CoACD, default settings), as computed (``from_cache`` False).

    Read from ``jug_parts_store`` into this process's memory of decompositions for every test that
    asks (a test may have made the process forget them), so that the test, or one that runs after
    it, finds them there instead of decomposing again.
    """
    from gmctl.objects import load_object
    from gmctl.sim.decompose import convex_parts
    from gmctl.store import Store

    return dataclasses.replace(convex_parts(load_object("jug"), cache=Store(jug_parts_store)), from_cache=False)


#: Dream settings of the small test stores: 3000 samples, a 3-tree forest of depth 6.
SMALL_DREAM = ["--samples", "3000", "--trees", "3", "--depth", "6"]


@pytest.fixture(scope="session")
def small_store_template(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A store bootstrapped once by ``gmctl dream`` with ``SMALL_DREAM`` (seed 0); copy it, never
    write to it (``helpers.copy_small_store``)."""
    path = tmp_path_factory.mktemp("template") / "store"
    result = run_cli(["dream", "--store", path, *SMALL_DREAM, "--json"])
    assert result.exit_code == 0, result.stderr
    return path


@pytest.fixture
def cli() -> Callable[..., CliResult]:
    """The CLI runner: ``cli(["hand", "--json"])`` -> CliResult."""
    return run_cli
