"""gmctl.workflow from Python: each command's one library call, without click."""

from __future__ import annotations

from contextlib import contextmanager

import h5py
import numpy as np
import pytest
import trimesh
from helpers import copy_small_store
from PIL import Image

from gmctl.errors import EmptyInputError, InputError, StoreError
from gmctl.grasp.quality import ferrari_canny
from gmctl.hand.collision import SelfCollisionChecker
from gmctl.hand.kinematics import forward_kinematics
from gmctl.hand.model import FINGERTIP_NAMES, JOINT_NAMES, LOWER, UPPER
from gmctl.manifold.heuristics import load_heuristic, planner_heuristic
from gmctl.objects import builtin_names, load_object
from gmctl.schemas import validate
from gmctl.sim.render import RenderSettings
from gmctl.store import Store
from gmctl.workflow import hand as hand_workflow
from gmctl.workflow import objects as objects_workflow
from gmctl.workflow import store as store_workflow
from gmctl.workflow.dream import DreamSettings, dream_store
from gmctl.workflow.execute import ExecuteSettings, execute_grasps, object_loader, read_grasps
from gmctl.workflow.experience import import_experiences
from gmctl.workflow.export import export_grasps, export_settings
from gmctl.workflow.hooks import Hooks
from gmctl.workflow.plan_many import ObjectSpec, PlanSettings, plan_objects
from gmctl.workflow.quality import quality_record
from gmctl.workflow.render import RenderJob, object_alone, read_pictures, render_pictures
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
    dreamt = dream_store(store, DreamSettings(changes=(("n_samples", 3000), ("m_max", 4)), trees=3, depth=6))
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


# ------------------------------------------------------------------ hand, objects, store, render, export
def test_hand_records_and_forward_kinematics():
    record = hand_workflow.hand_record()
    validate(record)
    assert [j["name"] for j in record["joints"]] == list(JOINT_NAMES) and record["fingertips"] == list(FINGERTIP_NAMES)
    joints = [0.0, 0.3, 0.3, 0.3, 0.3, 0.3, 0.3]
    fk = hand_workflow.fk_record([str(v) for v in joints])   # numeric strings, as the CLI passes them
    validate(fk)
    positions, normals = forward_kinematics(np.array(joints))
    np.testing.assert_allclose(fk["positions"], positions)
    np.testing.assert_allclose(fk["normals"], normals)
    assert fk["self_collision"] is False
    with pytest.raises(InputError, match="knuckle"):
        hand_workflow.fk_record([9.0, 0, 0, 0, 0, 0, 0])


def test_hand_samples_are_collision_free_and_repeat_with_the_seed(tmp_path):
    steps = []

    @contextmanager
    def progress(description, total):
        yield lambda n=1: steps.append(n)

    summary = hand_workflow.sample_configurations(50, 3, tmp_path / "a.h5", hooks=Hooks(progress=progress))
    validate(summary)
    assert summary["n"] == 50 and sum(steps) == 50
    hand_workflow.sample_configurations(50, 3, tmp_path / "b.h5")
    with h5py.File(tmp_path / "a.h5") as a, h5py.File(tmp_path / "b.h5") as b:
        joints = a["joints"][()]
        np.testing.assert_array_equal(joints, b["joints"][()])
    assert joints.shape == (50, 7) and np.all(joints >= LOWER) and np.all(joints <= UPPER)
    with SelfCollisionChecker() as checker:
        assert not np.any(checker.in_collision(joints))
    with pytest.raises(InputError, match="exists; pass --force"):
        hand_workflow.sample_configurations(5, 3, tmp_path / "a.h5")
    assert hand_workflow.write_urdf(tmp_path / "sdh.urdf").read_text() == hand_workflow.urdf_text()
    assert "<robot" in hand_workflow.urdf_text()


def test_objects_catalogue_show_and_export(tmp_path):
    records = objects_workflow.object_records()
    for record in records:
        validate(record)
    assert [r["name"] for r in records] == builtin_names()
    box = load_object("box")
    shown = objects_workflow.show_object("box")
    validate(shown)
    assert shown["mesh_hash"] == box.mesh_hash and shown["extents_m"] == pytest.approx(list(box.extents))
    exported = objects_workflow.export_object("box", tmp_path / "box.stl")
    assert exported["path"] == str(tmp_path / "box.stl")
    back = trimesh.load(tmp_path / "box.stl")
    np.testing.assert_allclose(back.bounds, box.mesh.bounds, atol=1e-6)
    with pytest.raises(InputError, match="exists; pass --force"):
        objects_workflow.export_object("box", tmp_path / "box.stl")
    with pytest.raises(InputError, match="ending in .stl, .obj, .ply"):
        objects_workflow.export_object("box", tmp_path / "box.xyz")
    assert not (tmp_path / "box.xyz").exists() and sorted(p.name for p in tmp_path.iterdir()) == ["box.stl"]


def test_store_log_verify_describe_and_clean(small_store_template, tmp_path):
    store = copy_small_store(small_store_template, tmp_path / "store")
    log = store_workflow.store_log(store)
    assert [r["generation"] for r in log] == [0] and log[0]["sha256"] == Store(store).load_generation(0).sha256
    validate(log[0])
    assert store_workflow.check_store(store).sound
    validate(store_workflow.describe(store), "gmctl.store/1")
    leftover = store / "generations" / ".tmp-gen-000001.h5"
    leftover.write_bytes(b"half a file")
    cleaned = store_workflow.clean_store(store)
    validate(cleaned)
    assert cleaned["removed"] == [str(leftover)] and not leftover.exists()
    with pytest.raises(StoreError):
        store_workflow.store_log(tmp_path / "nowhere")


def test_render_pictures_of_records_and_of_an_object_alone(tmp_path):
    box = load_object("box")
    ball_record = {"joints": [0.0] * 7, "pose": np.eye(4).tolist(), "object": {"name": "box"}, "index": 7}
    pictures, indices = read_pictures([(1, ball_record)], object_loader(None, 1.0))
    assert indices == [7] and pictures[0].obj.mesh_hash == box.mesh_hash and pictures[0].joints is not None
    with pytest.raises(InputError, match="line 2"):
        read_pictures([(1, ball_record), (2, {"pose": np.eye(4).tolist()})], object_loader(None, 1.0))
    settings = RenderSettings(width=64, height=48, views=1, caption=False)
    alone = object_alone("box")
    job = RenderJob(paths=(tmp_path / "a.png", tmp_path / "b.png"), settings=settings)
    record = render_pictures([alone, pictures[0]], job)
    validate(record)
    assert [f["path"] for f in record["files"]] == [str(tmp_path / "a.png"), str(tmp_path / "b.png")]
    images = [np.asarray(Image.open(tmp_path / name).convert("RGB")) for name in ("a.png", "b.png")]
    assert all(image.shape == (48, 64, 3) for image in images)
    assert not np.array_equal(images[0], images[1])   # the hand is in the second picture only
    assert (images[0].std(axis=(0, 1)) > 5).all()     # not a blank picture
    sheet = render_pictures([alone, pictures[0]], RenderJob(paths=(tmp_path / "sheet.png",), settings=settings,
                                                                    columns=2))
    cells = sheet["files"][0]
    assert sheet["grid"] and cells["grasps"] == [0, 1] and cells["width"] >= 128 and cells["height"] < 96   # one row
    before = (tmp_path / "a.png").read_bytes()
    with pytest.raises(InputError, match="exists; pass --force"):
        render_pictures([alone], RenderJob(paths=(tmp_path / "a.png",), settings=settings))
    assert (tmp_path / "a.png").read_bytes() == before


def test_export_keeps_valid_grasps_and_makes_robot_messages():
    pose = np.eye(4)
    records = [(1, {"joints": [0.0, 0.3, 0.3, 0.3, 0.3, 0.3, 0.3], "pose": pose.tolist(), "valid": True,
                    "object": {"name": "box"}}),
               (2, {"joints": [0.0] * 7, "pose": pose.tolist(), "valid": False, "object": {"name": "box"}})]
    settings = export_settings(approach_distance=0.02)
    assert settings.approach_min_distance == 0.02 and settings.retreat_min_distance == 0.05
    moveit = export_grasps(records, "moveit", settings)
    assert moveit.read == 2 and moveit.left_out == 0 and len(moveit.records) == 2 and moveit.csv is None
    for record in moveit.records:
        validate(record)
    kept = export_grasps(records, "csv", settings, valid_only=True)
    lines = kept.csv.strip().split("\n")
    assert kept.left_out == 1 and len(lines) == 2 and lines[0].startswith("id,index")
    joints = export_grasps(records, "jointstate", settings).records
    assert [r["schema"] for r in joints] == ["gmctl.jointstate/1"] * 2
    with pytest.raises(EmptyInputError, match="no grasp records in grasps.ndjson"):
        export_grasps([], "csv", settings, where="grasps.ndjson")
    with pytest.raises(InputError, match="unknown export format"):
        export_grasps(records, "yaml", settings)
