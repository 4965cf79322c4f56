"""``gmctl plan``: NDJSON records, exit codes, R* fall-back, clean errors."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import assert_clean_error, copy_small_store, run_cli

from gmctl.errors import EXIT_FAILURE, EXIT_INPUT, EXIT_USAGE
from gmctl.schemas import validate

SMALL = ["--samples", "3000", "--trees", "3", "--depth", "6"]


@pytest.fixture(scope="module")
def store(tmp_path_factory, small_store_template):
    """Generation 0 of ``gmctl dream`` with SMALL (the session's, copied)."""
    return copy_small_store(small_store_template, tmp_path_factory.mktemp("plan") / "store")


@pytest.fixture(scope="module")
def box_plan(store):
    return run_cli(["plan", "--object", "box", "-n", "2", "--store", store, "--seed", "3"])


def untimed(records):
    return [{k: v for k, v in r.items() if k not in ("time_s", "timings")} for r in records]


def test_plan_prints_valid_records(box_plan, store):
    records = box_plan.ndjson()
    assert len(records) == 2
    for index, record in enumerate(records):
        validate(record)
        assert record["index"] == index and record["object"]["name"] == "box"
        assert record["heuristic"] == "forest" and record["generation"] == 0 and record["seed"] == 3
    any_invalid = not all(r["valid"] for r in records)
    assert box_plan.exit_code == (EXIT_FAILURE if any_invalid else 0), box_plan.stderr
    assert "valid grasps on box" in box_plan.stderr
    # the hierarchy went into the store's cache
    assert list((store / "cache").glob("*hfts*"))


def test_same_seed_same_output_and_grasp_k_whatever_n(box_plan, store):
    again = run_cli(["plan", "--object", "box", "-n", "1", "--store", store, "--seed", "3"])
    assert untimed(again.ndjson()) == untimed(box_plan.ndjson()[:1])


def test_kdtree_and_alpha_are_recorded(store):
    result = run_cli(["plan", "--object", "rivella", "-n", "1", "--store", store, "--heuristic", "kdtree",
                      "--alpha", "0.5", "--iterations", "10", "--attempts", "3"])
    assert result.exit_code in (0, EXIT_FAILURE), result.stderr
    (record,) = result.ndjson()
    validate(record)
    assert record["heuristic"] == "kdtree" and record["alpha"] == 0.5 and record["iterations"] == 10
    assert record["attempts"] <= 3


def test_rstar_falls_back_on_an_object_outside_its_data(store):
    from gmctl.hand.collision import sample_free
    from gmctl.heuristic.training import fingertip_codes
    from gmctl.objects import load_object
    from gmctl.store import Store

    box = load_object("box")
    joints = sample_free(150, seed=1)
    Store(store).add_experiences({"joints": joints, "object": np.full(150, "box"),
                                  "mesh_hash": np.full(150, box.mesh_hash), "code": fingertip_codes(joints),
                                  "r": np.random.default_rng(0).uniform(0, 0.05, 150),
                                  "quality": np.full(150, 0.1)}, source="import")
    trained = run_cli(["train", "--store", store])
    assert trained.exit_code == 0, trained.stderr

    other = run_cli(["plan", "--object", "rivella_big", "-n", "1", "--store", store, "--heuristic", "rstar"])
    assert other.exit_code in (0, EXIT_FAILURE), other.stderr
    # decided by the data: rivella_big's contact triples lie far beyond the 0-5 cm of r R* was trained on
    assert "does not cover 'rivella_big'" in other.stderr
    assert "forest" in other.stderr
    (record,) = other.ndjson()
    validate(record)
    assert record["heuristic"] == "forest" and "note" in record

    seen = run_cli(["plan", "--object", "box", "-n", "1", "--store", store, "--heuristic", "rstar"])
    assert seen.exit_code in (0, EXIT_FAILURE), seen.stderr
    (record,) = seen.ndjson()
    validate(record)
    assert record["heuristic"] == "rstar" and record["alpha"] is None and "note" not in record


def test_unknown_object_fails_cleanly(tmp_path):
    result = run_cli(["plan", "--object", "teapot", "--store", tmp_path / "s"])
    assert_clean_error(result, EXIT_INPUT, "teapot")
    assert result.stdout == ""
    assert not (tmp_path / "s").exists()


def test_broken_mesh_fails_cleanly(tmp_path):
    mesh = tmp_path / "broken.stl"
    mesh.write_text("solid broken\nthis is not a mesh\n")
    result = run_cli(["plan", "--mesh", mesh, "--store", tmp_path / "s"])
    assert_clean_error(result, EXIT_INPUT, "broken.stl")
    assert result.stdout == ""
    assert not (tmp_path / "s").exists()


@pytest.mark.parametrize("args", [[], ["--object", "box", "--pose-index", "1"], ["--object", "box", "--seed", "-1"],
                                  ["--object", "box", "--heuristic", "svm"], ["--object", "box", "--attempts", "0"],
                                  ["--object", "box", "--alpha", "nan"],
                                  ["--object", "box", "--alpha", "-1"]])  # it steered the search off the manifold
def test_usage_errors(tmp_path, args):
    result = run_cli(["plan", *args, "--store", tmp_path / "s"])
    assert_clean_error(result, EXIT_USAGE)
    assert not (tmp_path / "s").exists()


def test_help_has_an_example():
    result = run_cli(["plan", "--help"])
    assert result.exit_code == 0
    assert "Example" in result.stdout and "gmctl plan --object" in result.stdout
