"""``gmctl plan --support-plane`` | ``gmctl execute --support-plane --physics``: records, errors, the cache."""

from __future__ import annotations

import json

import pytest
from helpers import assert_clean_error, copy_small_store, run_cli

from gmctl.errors import EXIT_FAILURE, EXIT_INPUT, EXIT_USAGE
from gmctl.schemas import validate


@pytest.fixture(scope="module")
def store(tmp_path_factory, small_store_template):
    """Generation 0 of ``gmctl dream`` with conftest.SMALL_DREAM (the session's, copied)."""
    return copy_small_store(small_store_template, tmp_path_factory.mktemp("support") / "store")


@pytest.fixture(scope="module")
def planned(store):
    result = run_cli(["plan", "--object", "box", "-n", "4", "--support-plane", "--store", store])
    assert result.exit_code in (0, EXIT_FAILURE), result.stderr
    return result


def test_plan_on_the_table_records_the_support(planned):
    records = planned.ndjson()
    assert len(records) == 4
    for record in records:
        validate(record)
        support = record["support"]
        assert support["pose_index"] == 0 and support["poses"] == 6
        assert support["plane"]["normal"] == [1.0, 0.0, 0.0] or abs(abs(support["plane"]["normal"][0]) - 1) < 1e-9


def test_execute_on_the_table_runs_the_lift_test(planned, store):
    result = run_cli(["execute", "--support-plane", "--physics", "--no-record", "--store", store],
                     input=planned.stdout)
    assert result.exit_code == 0, result.stderr
    outcomes = result.ndjson()
    assert len(outcomes) == 4
    for outcome in outcomes:
        validate(outcome)
        assert outcome["support"]["pose_index"] == 0
        if outcome["physics"] is not None:
            assert outcome["physics"]["test"] == "lift"
            assert set(outcome["physics"]["directions"]) == {"lift", "hold"}
    assert any(o["success"] for o in outcomes), [o["reason"] for o in outcomes]
    # the same grasps in free space: the pulls
    free = run_cli(["execute", "--physics", "--no-record", "--store", store], input=planned.stdout).ndjson()
    assert all(o["support"] is None for o in free)
    assert all(o["physics"]["test"] == "pull" for o in free if o["physics"] is not None)


def test_a_pose_the_object_does_not_have_is_refused(store):
    result = run_cli(["plan", "--object", "box", "--support-plane", "--pose-index", "6", "--store", store])
    assert_clean_error(result, EXIT_INPUT, "6 stable poses")
    assert result.stdout == ""


@pytest.mark.parametrize("args", [["plan", "--object", "box", "--pose-index", "1"],
                                  ["execute", "--shake"], ["execute", "--pose-index", "2"]])
def test_support_options_need_the_support_plane(store, args):
    assert_clean_error(run_cli([*args, "--store", store], input=""), EXIT_USAGE, "--support-plane")


def test_execute_physics_caches_the_jug_decomposition(store, tmp_path, jug_parts, monkeypatch):
    # jug_parts: decomposed in this process already (as a long-running process would have it);
    # the store has no cached copy (and no shared cache), so execute says it decomposes and writes it there
    monkeypatch.delenv("GMCTL_CACHE")
    plan = run_cli(["plan", "--object", "jug", "-n", "2", "--store", store])
    first = run_cli(["execute", "--physics", "--store", store], input=plan.stdout)
    assert first.exit_code == 0, first.stderr
    cached = sorted((store / "cache").glob("decomp-*.h5"))
    assert len(cached) == 1
    assert "decomposing jug" in first.stderr
    second = run_cli(["execute", "--physics", "--no-record", "--store", store], input=plan.stdout)
    assert "decomposing" not in second.stderr
    for outcome in map(json.loads, second.stdout.splitlines()):
        if outcome["physics"] is not None:
            assert outcome["physics"]["shape"] == "decomposition" and not outcome["physics"]["hull_approximation"]
    assert run_cli(["store", "verify", "--store", store]).exit_code == 0
