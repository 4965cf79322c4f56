"""One evolution step of the paper end to end: plan | execute | dream, on a small store."""

from __future__ import annotations

import pytest

from gmctl.schemas import validate
from gmctl.store import Store

SMALL = ["--samples", "3000", "--trees", "3", "--depth", "6"]


@pytest.fixture(scope="module")
def store_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("e2e") / "store"


def test_plan_execute_dream(cli, store_dir):
    # bootstrap generation 0 small, so the test stays fast
    boot = cli(["dream", "--store", store_dir, *SMALL, "--json"])
    assert boot.exit_code == 0, boot.stderr
    assert boot.json()["generation"] == 0
    store = Store(store_dir)

    # plan | execute
    plan = cli(["plan", "--object", "box", "-n", "3", "--iterations", "10", "--store", store_dir, "--seed", "1"])
    assert plan.exit_code in (0, 1), plan.stderr       # 1: some grasp had no valid realisation
    grasps = plan.ndjson()
    assert len(grasps) == 3 and any(g["valid"] for g in grasps)
    executed = cli(["execute", "-", "--store", store_dir], input=plan.stdout)
    assert executed.exit_code == 0, executed.stderr
    outcomes = executed.ndjson()
    assert len(outcomes) == 3
    for outcome, grasp in zip(outcomes, grasps, strict=True):
        validate(outcome)
        assert outcome["generation"] == 0 == grasp["generation"] and outcome["seed"] == grasp["seed"]
        if not grasp["valid"]:
            assert outcome["reason"] == "invalid_plan"
    successes = [o for o in outcomes if o["success"]]
    assert successes, [o["reason"] for o in outcomes]
    assert f"{len(successes)}/3 grasps succeeded; recorded batch" in executed.stderr

    # the experience batch is pending and holds the successes
    pending = store.pending_batches()
    assert len(pending) == 1
    experiences = store.load_experiences(pending)
    assert len(experiences) == len(successes)
    assert set(experiences.object.tolist()) == {"box"} and set(experiences.generation.tolist()) == {0}

    # dream consumes it: generation 1 with new samples around the experiences
    dream = cli(["dream", "--store", store_dir, *SMALL, "--json"])
    assert dream.exit_code == 0, dream.stderr
    summary = dream.json()
    assert summary["generation"] == 1 and summary["new_samples"] > 0
    assert summary["experiences"] == len(successes) and summary["batches"] == pending
    assert store.pending_batches() == []
    assert [info.index for info in store.generations()] == [0, 1]

    # nothing pending: a second dream writes nothing
    again = cli(["dream", "--store", store_dir, *SMALL, "--json"])
    assert again.exit_code == 0
    assert again.json()["generation"] is None and "nothing written" in again.stderr
    assert [info.index for info in store.generations()] == [0, 1]
