"""gmctl.workflow from Python: each command's one library call, without click."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import copy_small_store

from gmctl.errors import EmptyInputError, InputError
from gmctl.grasp.quality import ferrari_canny
from gmctl.manifold.heuristics import load_heuristic, planner_heuristic
from gmctl.objects import load_object
from gmctl.schemas import validate
from gmctl.store import Store
from gmctl.workflow.dream import DreamSettings, dream_store
from gmctl.workflow.execute import ExecuteSettings, execute_grasps, object_loader, read_grasps
from gmctl.workflow.experience import import_experiences
from gmctl.workflow.hooks import Hooks
from gmctl.workflow.plan_many import ObjectSpec, PlanSettings, plan_objects
from gmctl.workflow.quality import quality_record
from gmctl.workflow.report import ReportSettings, report

#: Three contacts around the ball's equator (radius 0.035 m), 120 degrees apart.
BALL_CONTACTS = {"positions": [[0.035, 0.0, 0.0], [-0.0175, 0.0303109, 0.0], [-0.0175, -0.0303109, 0.0]],
                 "normals": [[1.0, 0.0, 0.0], [-0.5, 0.8660254, 0.0], [-0.5, -0.8660254, 0.0]], "object": "ball"}


def test_quality_record_is_q1_of_the_contacts():
    ball = load_object("ball")
    record = quality_record(BALL_CONTACTS, mu=0.5)
    validate(record)
    expected = ferrari_canny(np.array(BALL_CONTACTS["positions"]), np.array(BALL_CONTACTS["normals"]),
                             ball.center_mass, ball.torque_scale, mu=0.5)
    assert record["q1"] == pytest.approx(expected) and record["q1"] > 0 and record["force_closure"]


def test_a_dream_with_nothing_pending_says_why_and_still_has_its_record(small_store_template, tmp_path):
    store = copy_small_store(small_store_template, tmp_path / "store")
    result = dream_store(store, DreamSettings())
    assert result.summary is None and result.reason == f"no pending experiences in {store}"
    validate(result.record)
    assert result.record["generation"] is None and result.record["newest"] == 0


def test_dream_settings_refuse_what_the_preset_cannot_take():
    with pytest.raises(InputError, match="rho"):
        DreamSettings(changes=(("beta", 2.0), ("rho", 1.0))).params()
    with pytest.raises(InputError, match="unknown preset"):
        DreamSettings(preset="fast").params()
    assert DreamSettings(changes=(("n_samples", 500),)).params().n_samples == 500


def test_plan_execute_dream_is_one_evolution_step(small_store_template, tmp_path):
    store = copy_small_store(small_store_template, tmp_path / "store")
    records = list(plan_objects([ObjectSpec("box")], store, PlanSettings(count=3, iterations=10)))
    assert len(records) == 3
    grasps = read_grasps(enumerate(records, start=1), object_loader(None, 1.0))
    seen = []
    judged = execute_grasps(grasps, store, ExecuteSettings(record=False), on_outcome=lambda line, o: seen.append(line))
    assert seen == [1, 2, 3] and judged.batch is None and not Store(store).pending_batches()
    for outcome in judged.outcomes:
        validate(outcome.to_record(line=1))
    recorded = execute_grasps(grasps, store, ExecuteSettings())
    assert [o.to_record() for o in recorded.outcomes] == [o.to_record() for o in judged.outcomes]
    assert recorded.successes > 0   # seed 0 on this store: some grasps hold (a dream needs experiences)
    assert Store(store).pending_batches() == [recorded.batch]
    dreamt = dream_store(store, DreamSettings(changes=(("n_samples", 3000),), trees=3, depth=6))
    assert dreamt.summary is not None and dreamt.record["generation"] == 1
    assert dreamt.record["experiences"] == recorded.successes
    validate(dreamt.record)


def test_read_grasps_checks_every_record_first():
    good = {"joints": [0.0] * 7, "pose": np.eye(4).tolist(), "object": {"name": "box"}}
    with pytest.raises(InputError, match="line 2: .*joints"):
        read_grasps([(1, good), (2, {"pose": np.eye(4).tolist(), "object": "box"})], object_loader(None, 1.0))
    with pytest.raises(EmptyInputError, match="no grasp records in grasps.ndjson"):
        read_grasps([], object_loader(None, 1.0), "grasps.ndjson")


def test_report_of_a_store_and_its_notes(small_store_template, tmp_path):
    store = copy_small_store(small_store_template, tmp_path / "store")
    notes = []
    result = report(store, ReportSettings(), Hooks(info=notes.append))
    assert [row["generation"] for row in result.rows] == [0] and result.full is None and notes == []
    for row in result.rows:
        validate(row)
    empty = report(tmp_path / "empty", ReportSettings(), Hooks(info=notes.append))
    assert empty.rows == [] and notes == [f"{tmp_path / 'empty'} has no generation yet; run 'gmctl dream' or "
                                          "'gmctl plan' first"]


def test_import_experiences_dry_run_writes_nothing(small_store_template, tmp_path):
    store = copy_small_store(small_store_template, tmp_path / "store")
    records = [(1, {"joints": [0.5, 0.0, 0.3, 0.0, 0.3, 0.0, 0.3], "object": "box"}),
               (2, {"schema": "gmctl.grasp/1", "valid": False, "joints": [0.0] * 7, "object": "box"})]
    result = import_experiences(records, store, dry_run=True)
    assert result.count == 1 and result.skipped == 1 and result.record["batch"] is None
    validate(result.record)
    assert not Store(store).pending_batches()
    written = import_experiences(records, store)
    assert Store(store).pending_batches() == [written.record["batch"]]


def test_loaded_heuristic_names_its_source(small_store_template, tmp_path):
    store = Store(copy_small_store(small_store_template, tmp_path / "store"))
    forest = load_heuristic(store, "forest")
    generation = store.load_generation(0)
    assert (forest.kind, forest.generation, forest.source_sha256) == ("forest", 0, generation.sha256)
    assert forest.source == str(generation.path)
    kdtree = load_heuristic(store, "kdtree")
    assert kdtree.kind == "kdtree" and kdtree.source_sha256 == generation.sha256
    loaded = {}
    chosen, note = planner_heuristic(store, "forest", load_object("box"), loaded=loaded)
    assert note is None and chosen.kind == "forest" and set(loaded) == {"forest"}
