"""Dreaming end to end on a small store: bootstrap, evolution, cron behaviour, R*, report."""

from __future__ import annotations

import multiprocessing

import numpy as np
import pytest
from helpers import assert_clean_error, assert_integer_generation_ticks, copy_small_store

from gmctl.errors import EXIT_INSUFFICIENT, EXIT_LOCKED, EXIT_STORE
from gmctl.heuristic.training import fingertip_codes
from gmctl.schemas import validate
from gmctl.store import Store

#: A test-sized store. The default beta and rho evolve slowly (tens of generations, a few new
#: samples per experience at 10^5); these faster constants give whole samples at N_i = 3000.
#: BIC tries up to 4 components (the default 8 takes twice as long; the experiences here are
#: two clusters).
SMALL = ["--samples", "3000", "--trees", "3", "--depth", "6", "--beta", "0.032", "--rho", "0.05", "--m-max", "4"]
#: Two clusters of grasp-like configurations (as experiences on two objects would be).
#: Both collision-free, fingertips 5-8 cm apart.
CENTRES = np.array([[0.2, -0.3, 0.8, -0.3, 0.8, -0.3, 0.8],
                    [1.0, -0.4, 0.7, -0.4, 0.7, -0.4, 0.7]])


def experiences(n=40, seed=0):
    rng = np.random.default_rng(seed)
    joints = CENTRES[np.arange(n) % 2] + rng.normal(0, 0.05, (n, 7))
    joints = np.clip(joints, [0] + [-1.5] * 6, [1.5] * 7)
    from gmctl.hand.collision import SelfCollisionChecker

    assert not SelfCollisionChecker().in_collision(joints).any()
    return {"joints": joints, "object": np.where(np.arange(n) % 2, "box", "rivella"),
            "code": fingertip_codes(joints), "r": rng.uniform(0.0, 0.02, n), "quality": np.full(n, 0.1)}


@pytest.fixture
def small_store(tmp_path, small_store_template):
    """Generation 0 as ``gmctl dream`` bootstraps it with SMALL (a copy of the session's)."""
    return copy_small_store(small_store_template, tmp_path / "s")


def test_bootstrap_writes_generation_zero(small_store, cli):
    store = Store(small_store)
    [info] = store.generations()
    assert info.index == 0 and info.n_samples == 3000
    generation = store.latest_generation()
    assert generation.gmm is None
    samples = generation.samples
    assert samples.shape == (3000, 7)
    assert np.all(samples >= np.array([0] + [-np.pi / 2] * 6) - 1e-12)
    # the forest's and the kd-tree's held-out errors are real, positive figures
    assert 0 < info.stats["holdout_error_m"] < 0.1
    # the baseline stands on its own uniform samples, so the held-out ones are new to it too
    assert 1e-4 < info.stats["kdtree_holdout_error_m"] < 0.1


def test_dream_without_pending_experiences_writes_nothing(small_store, cli):
    result = cli(["dream", "--store", small_store, *SMALL, "--json"])
    assert result.exit_code == 0
    record = result.json()  # --json always prints a record, null generation when none was written
    validate(record)
    assert record["generation"] is None and record["newest"] == 0
    assert record["reason"].startswith("no pending experiences") and record["experiences"] == 0
    assert "no pending experiences" in result.stderr
    assert len(Store(small_store).generations()) == 1
    plain = cli(["dream", "--store", small_store, *SMALL])
    assert plain.exit_code == 0 and plain.stdout == ""


def test_dream_evolves_towards_experiences(small_store, cli):
    store = Store(small_store)
    batch = store.add_experiences(experiences(), source="import")
    before = store.latest_generation().samples
    result = cli(["dream", "--store", small_store, *SMALL, "--json"])
    assert result.exit_code == 0, result.stderr
    record = result.json()
    validate(record)
    assert record["generation"] == 1
    assert record["new_samples"] > 0
    assert record["experiences"] == 40
    assert record["components"] >= 1
    assert record["batches"] == [batch]
    assert store.pending_batches() == []
    after = store.latest_generation()
    assert after.parent == 0 and after.info.parent_sha256 == store.load_generation(0).sha256

    def near(samples):
        distance = np.linalg.norm(samples[:, None, :] - CENTRES[None], axis=2).min(axis=1)
        return np.mean(distance < 0.3)

    assert near(after.samples) > near(before) + 0.01
    # the consumed experiences and their N_r are recorded
    assert after.experience_joints.shape == (40, 7)
    assert after.n_r.sum() >= record["new_samples"]  # S_n never exceeds what Eq. 6 asked


def test_same_seed_same_generation_bit_for_bit(tmp_path, cli):
    paths = []
    for name in ("a", "b"):
        path = tmp_path / name
        assert cli(["dream", "--store", path, *SMALL, "--seed", "7"]).exit_code == 0
        Store(path).add_experiences(experiences(seed=3), source="import")
        assert cli(["dream", "--store", path, *SMALL, "--seed", "7"]).exit_code == 0
        paths.append(path)
    a, b = (Store(p).latest_generation().load() for p in paths)
    assert np.array_equal(a.samples, b.samples)
    assert np.array_equal(a.holdout, b.holdout)
    fa, fb = a.forest_arrays, b.forest_arrays
    assert fa.keys() == fb.keys()
    assert all(np.array_equal(fa[k], fb[k]) for k in fa)
    assert a.stats["new_samples"] == b.stats["new_samples"]


def test_different_seed_different_generation(tmp_path, cli):
    samples = []
    for seed in ("1", "2"):
        path = tmp_path / seed
        assert cli(["dream", "--store", path, *SMALL, "--seed", seed]).exit_code == 0
        samples.append(Store(path).latest_generation().samples)
    assert not np.array_equal(*samples)


def _hold_lock(path, ready, release):
    store = Store(path)
    with store.lock():
        ready.set()
        release.wait(30)


def test_second_dream_while_one_runs_exits_locked(small_store, cli):
    Store(small_store).add_experiences(experiences(), source="import")
    context = multiprocessing.get_context("spawn")
    ready, release = context.Event(), context.Event()
    holder = context.Process(target=_hold_lock, args=(str(small_store), ready, release))
    holder.start()
    try:
        assert ready.wait(30)
        result = cli(["dream", "--store", small_store, *SMALL])
        assert_clean_error(result, EXIT_LOCKED, "LOCK", str(holder.pid))
    finally:
        release.set()
        holder.join(30)
    # nothing was consumed: the next dream does the work
    assert len(Store(small_store).pending_batches()) == 1
    assert cli(["dream", "--store", small_store, *SMALL]).exit_code == 0


def test_dream_killed_midway_leaves_previous_generation(small_store, cli, monkeypatch):
    store = Store(small_store)
    store.add_experiences(experiences(), source="import")
    import gmctl.manifold.dream as dreaming

    def crash(*args, **kwargs):
        raise KeyboardInterrupt  # as if killed while training

    monkeypatch.setattr(dreaming, "train_forest", crash)
    result = cli(["dream", "--store", small_store, *SMALL])
    assert result.exit_code == 130
    assert [g.index for g in store.generations()] == [0]
    assert len(store.pending_batches()) == 1
    assert store.verify().sound
    monkeypatch.undo()
    assert cli(["dream", "--store", small_store, *SMALL]).exit_code == 0
    assert [g.index for g in store.generations()] == [0, 1]


def test_bad_dream_parameters_are_refused(small_store, cli):
    result = cli(["dream", "--store", small_store, "--beta", "0.5", "--rho", "0.1"])
    assert_clean_error(result, 2, "rho")  # a wrong command line (README: exit 2)
    assert len(Store(small_store).generations()) == 1


def test_train_refuses_too_few_experiences(small_store, cli):
    Store(small_store).add_experiences(experiences(20), source="import")
    result = cli(["train", "--store", small_store])
    assert_clean_error(result, EXIT_INSUFFICIENT, "at least", "20")
    assert Store(small_store).latest_rstar() is None


def test_train_on_a_mistyped_store_creates_nothing(cli, tmp_path):
    result = cli(["train", "--store", tmp_path / "stroe"])
    assert_clean_error(result, EXIT_STORE, "is not a store", "--store")
    assert list(tmp_path.iterdir()) == []  # taking the lock made the folder and its LOCK


def test_train_writes_a_versioned_rstar(small_store, cli):
    store = Store(small_store)
    for seed in range(3):
        store.add_experiences(experiences(60, seed=seed), source="import")
    result = cli(["train", "--store", small_store, "--json"])
    assert result.exit_code == 0, result.stderr
    record = result.json()
    validate(record)
    assert record["experiences"] == 180 and record["objects"] == ["box", "rivella"]
    stored = store.latest_rstar()
    assert stored.version == 1 and len(stored.batches) == 3
    from gmctl.heuristic.loading import load_rstar

    model, generation = load_rstar(store)
    X = np.column_stack([fingertip_codes(CENTRES), [0.01, 0.01]])
    theta, reach = model.predict(X)
    assert theta.shape == (2, 7) and np.all(np.isfinite(reach))
    assert np.abs(theta - CENTRES).max() < 0.3
    second = cli(["train", "--store", small_store, "--json"]).json()
    assert second["path"].endswith("rstar-000002.h5")


def test_report_lists_generations(small_store, cli, tmp_path):
    Store(small_store).add_experiences(experiences(), source="import")
    assert cli(["dream", "--store", small_store, *SMALL]).exit_code == 0
    result = cli(["report", "--store", small_store, "--json"])
    assert result.exit_code == 0
    rows = result.json()
    assert [r["generation"] for r in rows] == [0, 1]
    for row in rows:
        validate(row)
    assert rows[1]["new_samples"] > 0 and rows[1]["experiences"] == 40
    # a link where the plots used to be written first (a fixed temporary name) is never written through
    (tmp_path / "plots").mkdir()
    victim = tmp_path / "victim.txt"
    victim.write_text("precious")
    (tmp_path / "plots" / ".tmp-new_samples.png").symlink_to(victim)
    table = cli(["report", "--store", small_store, "--plot", tmp_path / "plots"])
    assert table.exit_code == 0
    assert "generations in" in table.stdout and "P.1" in table.stdout  # the table is the output
    assert "wrote" in table.stderr and "generations in" not in table.stderr  # notes on stderr
    assert sorted(p.name for p in (tmp_path / "plots").iterdir()) == [
        ".tmp-new_samples.png", "holdout_error.png", "manifold_pca.png", "new_samples.png"]  # nothing left over
    assert victim.read_text() == "precious"
    from PIL import Image

    from gmctl.report.plots import report_figures

    figures = report_figures(Store(small_store), rows)
    for name in ("new_samples.png", "holdout_error.png"):
        assert_integer_generation_ticks(figures[name].axes[0])
    first, second = figures["manifold_pca.png"].axes
    assert first.get_shared_x_axes().joined(first, second) and first.get_shared_y_axes().joined(first, second)
    assert first.get_xlabel().startswith("PC1") and first.get_ylabel().startswith("PC2")
    # the constrained layout fits the canvas: the file keeps the size asked for (6 x 3.5 in at 110 dpi)
    assert Image.open(tmp_path / "plots" / "new_samples.png").size == (660, 385)


def test_report_on_empty_store(tmp_path, cli):
    result = cli(["report", "--store", tmp_path / "empty", "--json"])
    assert result.exit_code == 0
    assert result.json() == []


def test_the_same_experiences_recorded_twice_are_dreamt_of_once(small_store, cli):
    store = Store(small_store)
    store.add_experiences(experiences(20, seed=1))
    assert cli(["dream", "--store", small_store, *SMALL]).exit_code == 0
    store.add_experiences(experiences(20, seed=1))  # the README's loop typed twice: the same grasps
    again = cli(["dream", "--store", small_store, *SMALL, "--json"])
    assert again.exit_code == 0 and again.json()["generation"] is None
    assert "repeat" in again.json()["reason"] and len(store.generations()) == 2
    store.add_experiences(experiences(10, seed=2))  # then new ones arrive
    record = cli(["dream", "--store", small_store, *SMALL, "--json"]).json()
    assert record["generation"] == 2 and len(record["batches"]) == 2  # both batches consumed ...
    newest = store.latest_generation()
    assert newest.experience_joints.shape == (10, 7)  # ... the repeats left out
    assert newest.stats["repeated_experiences"] == 20
    np.testing.assert_array_equal(newest.experience_joints, experiences(10, seed=2)["joints"])


def test_balanced_random_preset_waits_for_its_experiences(small_store, cli):
    from gmctl.manifold.schedule import experiences_to_wait_for

    needed = int(experiences_to_wait_for(0, 1, "balanced-random").sum())
    store = Store(small_store)
    store.add_experiences({k: v[: needed - 1] for k, v in experiences(n=60).items()}, source="import")
    waiting = cli(["dream", "--store", small_store, *SMALL, "--preset", "balanced-random", "--json"])
    assert waiting.exit_code == 0 and waiting.json()["generation"] is None
    assert f"waits for {needed} experiences" in waiting.stderr and len(store.generations()) == 1
    store.add_experiences({k: v[:1] for k, v in experiences(n=2, seed=9).items()}, source="import")
    done = cli(["dream", "--store", small_store, *SMALL, "--preset", "balanced-random", "--json"])
    assert done.exit_code == 0, done.stderr
    assert done.json()["experiences"] == needed and len(store.generations()) == 2
    stats = store.latest_generation().stats
    assert stats["bic_choice"]["parent_m"] is None  # generation 0 is uniform: no mixture to start from
    assert stats["fixed_holdout_error_m"] > 0 and set(stats["reach_scale"]) == {"forest", "kdtree"}


def test_a_generations_experiences_line_up_with_its_experience_joints(small_store, cli):
    store = Store(small_store)
    store.add_experiences(experiences(20, seed=1))
    assert cli(["dream", "--store", small_store, *SMALL]).exit_code == 0
    store.add_experiences(experiences(20, seed=1))  # repeats ...
    store.add_experiences(experiences(6, seed=4))   # ... and new ones, dreamt of together
    assert cli(["dream", "--store", small_store, *SMALL]).exit_code == 0
    for info in store.generations()[1:]:
        rows = store.experiences_of(info)
        generation = store.load_generation(info.index)
        np.testing.assert_array_equal(rows.joints, generation.experience_joints)
        assert len(rows.object) == generation.experience_joints.shape[0]
