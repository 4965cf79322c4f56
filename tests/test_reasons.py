"""One list of failure reasons: the enum, the tuples the planner and simulator use, the schemas."""

from __future__ import annotations

import json

from gmctl.grasp.reasons import (
    EXECUTION_REASONS,
    PHYSICS_REASONS,
    PLANNING_REASONS,
    REALISATION_REASONS,
    FailureReason,
    PhysicsReason,
    reason_text,
)
from gmctl.planner import realise
from gmctl.schemas import load_schema
from gmctl.sim import execute, physics


def test_reasons_are_the_documented_strings():
    assert {reason.value for reason in FailureReason} == {
        "error_above_tolerance", "self_collision", "object_collision", "no_force_closure", "table_collision",
        "outside_region", "invalid_plan", "cannot_open", "link_collision", "no_contact", "low_quality",
        "physics_drop"}
    assert [reason.value for reason in PhysicsReason] == ["unstable_start", "dropped", "slipped"]
    assert FailureReason.NO_FORCE_CLOSURE == "no_force_closure" and f"{FailureReason.NO_CONTACT}" == "no_contact"
    # a record carries the plain string; JSON is the same either way
    text = reason_text(FailureReason.LOW_QUALITY)
    assert type(text) is str and text == "low_quality" and reason_text(None) is None
    assert json.dumps({"reason": FailureReason.LOW_QUALITY}) == json.dumps({"reason": "low_quality"})


def test_the_modules_use_the_one_list():
    assert realise.REASONS is REALISATION_REASONS
    assert execute.REASONS is EXECUTION_REASONS
    assert physics.PHYSICS_REASONS is PHYSICS_REASONS
    assert set(REALISATION_REASONS) < set(PLANNING_REASONS) <= set(FailureReason)
    assert len(set(EXECUTION_REASONS)) == len(EXECUTION_REASONS)


def test_the_record_schemas_list_the_same_reasons():
    outcome = load_schema("gmctl.outcome/1")
    assert outcome["properties"]["reason"]["enum"] == [None, *EXECUTION_REASONS]
    assert outcome["$defs"]["physics"]["properties"]["reason"]["enum"] == [None, *PHYSICS_REASONS]
    assert load_schema("gmctl.ik/1")["properties"]["reason"]["enum"] == [None, *REALISATION_REASONS]
    described = load_schema("gmctl.grasp/1")["properties"]["reason"]["description"]
    assert all(reason in described for reason in PLANNING_REASONS)
