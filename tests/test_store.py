"""The HDF5 store: atomic writes, experience batches, the writer lock, verify, schema refusal."""

from __future__ import annotations

import json
import logging
import multiprocessing
import os
import signal

import h5py
import numpy as np
import pytest

from gmctl.errors import InputError, LockedError, StoreError
from gmctl.schemas import validate
from gmctl.store import (
    ExperienceBatch,
    GenerationData,
    SharedCache,
    Store,
    content_digest,
    describe_store,
    open_checked,
    verify_store,
    write_h5_atomic,
)
from gmctl.store.layout import GENERATION_SCHEMA

FORK = multiprocessing.get_context("fork")


# ---------------------------------------------------------------- helpers
def generation_data(rng, parent=-1, n=60, consumed=(), n_exp=0, parent_sha256=None):
    m = 0 if parent < 0 else 2
    return GenerationData(
        samples=rng.uniform(-1, 1, size=(n, 7)),
        forest_arrays={"node/threshold": rng.normal(size=5), "node/feature": np.arange(5),
                       "n_trees": np.array(3), "names": np.array(["a", "bc"])},
        holdout=rng.uniform(-1, 1, size=(10, 7)), seed=7, parent=parent, parent_sha256=parent_sha256,
        params={"beta": 1.0, "rho": 0.5, "sigma": 0.1, "n_samples": n, "forest": {"n_trees": 3}},
        gmm=None if m == 0 else {"weights": np.full(m, 1 / m), "means": rng.normal(size=(m, 7)),
                                 "covariances": np.tile(np.eye(7), (m, 1, 1))},
        n_r=np.arange(n_exp), experience_joints=rng.normal(size=(n_exp, 7)),
        consumed_batches=list(consumed),
        stats={"new_samples": int(np.arange(n_exp).sum()), "components": m, "holdout_error_m": 0.01,
               "kdtree_holdout_error_m": float("nan"), "timings_s": {"gmm": 0.1}})


def experience_arrays(rng, n=4, obj="box"):
    return {"joints": rng.uniform(-1, 1, size=(n, 7)), "object": obj, "code": rng.random((n, 6)),
            "r": rng.random(n), "quality": rng.random(n)}


def write_chain(store, rng, count=2):
    """Generations 0..count-1, each consuming one new batch (after 0)."""
    with store.lock():
        store.write_generation(generation_data(rng))
        for index in range(1, count):
            batch = store.add_experiences(experience_arrays(rng, 3))
            store.write_generation(generation_data(rng, parent=index - 1, consumed=[batch], n_exp=3))


def flip_dataset_bytes(path, dataset):
    with h5py.File(path, "r") as h5:
        offset = h5[dataset].id.get_offset()
    assert offset is not None
    with open(path, "r+b") as fh:
        fh.seek(offset + 3)
        byte = fh.read(1)
        fh.seek(offset + 3)
        fh.write(bytes([byte[0] ^ 0xFF]))


# ---------------------------------------------------------------- generations
def test_generation_round_trip_lazy_and_eager(tmp_path):
    rng = np.random.default_rng(0)
    store = Store(tmp_path / "store")
    assert store.generations() == [] and store.latest_generation() is None
    data0 = generation_data(rng)
    with store.lock():
        path0 = store.write_generation(data0)
        assert path0.name == "gen-000000.h5"
        parent = store.latest_generation()
        batch = store.add_experiences(experience_arrays(rng, 3))
        data1 = generation_data(rng, parent=0, consumed=[batch], n_exp=3, parent_sha256=parent.sha256)
        path1 = store.write_generation(data1)
    assert path1.name == "gen-000001.h5"
    infos = store.generations()
    assert [g.index for g in infos] == [0, 1]
    assert infos[1].parent == 0 and infos[1].parent_sha256 == infos[0].sha256
    assert infos[1].consumed == [batch] and infos[1].n_samples == 60 and infos[1].n_experiences == 3
    assert infos[0].stats["kdtree_holdout_error_m"] is None  # NaN stored as JSON null
    assert infos[1].params["forest"] == {"n_trees": 3}

    g0 = store.load_generation(0)
    assert g0.gmm is None  # uniform
    np.testing.assert_array_equal(g0.samples, data0.samples)
    lazy = store.latest_generation()
    eager = store.load_generation(1, eager=True)
    for gen in (lazy, eager):
        assert gen.index == 1 and gen.seed == 7
        np.testing.assert_array_equal(gen.samples, data1.samples)
        np.testing.assert_array_equal(gen.holdout, data1.holdout)
        np.testing.assert_array_equal(gen.gmm["covariances"], data1.gmm["covariances"])
        np.testing.assert_array_equal(gen.n_r, [0, 1, 2])
        assert set(gen.forest_arrays) == {"node/threshold", "node/feature", "n_trees", "names"}
        np.testing.assert_array_equal(gen.forest_arrays["node/feature"], np.arange(5))
        assert gen.forest_arrays["names"].tolist() == ["a", "bc"]
    with pytest.raises(InputError, match="no generation 5.*newest is 1"):
        store.load_generation(5)


def test_write_generation_needs_the_lock_and_the_right_parent(tmp_path):
    rng = np.random.default_rng(1)
    store = Store(tmp_path)
    with pytest.raises(RuntimeError, match="writer lock"):
        store.write_generation(generation_data(rng))
    with store.lock():
        store.write_generation(generation_data(rng))
        with pytest.raises(StoreError, match="newest generation .* is 0.*derived from -1"):
            store.write_generation(generation_data(rng))  # a stale dream of an empty store
        with pytest.raises(StoreError, match="replaced"):
            store.write_generation(generation_data(rng, parent=0, parent_sha256="0" * 64))
        with pytest.raises(InputError, match="samples has shape"):
            bad = generation_data(rng, parent=0)
            bad.samples = np.zeros((5, 6))
            store.write_generation(bad)
    assert [g.index for g in store.generations()] == [0]


def test_interrupted_write_leaves_no_partial_file(tmp_path):
    rng = np.random.default_rng(2)
    store = Store(tmp_path)
    data = generation_data(rng)
    data.forest_arrays["bad"] = np.array([object()], dtype=object)  # refused mid-write, after samples
    with store.lock():
        with pytest.raises(InputError, match="pickling"):
            store.write_generation(data)
    assert store.generations() == [] and store.latest_generation() is None
    assert list((tmp_path / "generations").iterdir()) == []  # no .tmp-* either

    def fill(h5):
        h5.create_dataset("x", data=np.arange(10))
        raise KeyboardInterrupt  # even a Ctrl-C mid-write

    with pytest.raises(KeyboardInterrupt):
        write_h5_atomic(tmp_path / "generations" / "gen-000000.h5", fill)
    assert list((tmp_path / "generations").iterdir()) == []


def test_immutable_files_are_never_rewritten(tmp_path):
    path = tmp_path / "x.h5"
    write_h5_atomic(path, lambda h5: h5.create_dataset("x", data=[1]))
    with pytest.raises(FileExistsError):
        write_h5_atomic(path, lambda h5: h5.create_dataset("x", data=[2]))
    with h5py.File(path, "r") as h5:
        assert h5["x"][0] == 1


# ---------------------------------------------------------------- experiences
def test_experience_batches_and_pending_bookkeeping(tmp_path):
    rng = np.random.default_rng(3)
    store = Store(tmp_path)
    a = store.add_experiences(experience_arrays(rng, 2))
    b = store.add_experiences(ExperienceBatch.from_arrays(experience_arrays(rng, 3, "pen")))
    c = store.add_experiences(experience_arrays(rng, 4), source="import")
    assert store.add_experiences({"joints": np.zeros((0, 7)), "object": []}) is None  # empty: not written
    assert store.experience_batches() == sorted([a, b, c]) == [a, b, c]
    assert store.pending_batches() == [a, b, c]
    with store.lock():
        store.write_generation(generation_data(rng))
        store.write_generation(generation_data(rng, parent=0, consumed=[a, b], n_exp=5))
        with pytest.raises(StoreError, match="consumed by an earlier generation"):
            store.write_generation(generation_data(rng, parent=1, consumed=[a], n_exp=2))
        with pytest.raises(StoreError, match="is not in"):
            store.write_generation(generation_data(rng, parent=1, consumed=["20990101T000000.000000Z-1-00000000"]))
    assert store.pending_batches() == [c]
    pending = store.load_experiences(store.pending_batches())
    assert len(pending) == 4 and set(pending.batch) == {c} and set(pending.source) == {"import"}
    everything = store.load_experiences()
    assert len(everything) == 9
    assert everything.object.tolist() == ["box"] * 2 + ["pen"] * 3 + ["box"] * 4
    assert everything.batch.tolist() == [a] * 2 + [b] * 3 + [c] * 4
    assert everything.code.shape == (9, 6) and everything.generation.tolist() == [-1] * 9
    assert np.all(np.isnan(Store(tmp_path / "empty").load_experiences().r))
    assert len(Store(tmp_path / "empty").load_experiences()) == 0
    with pytest.raises(InputError, match="no experience batch"):
        store.load_experiences(["nope"])


@pytest.mark.parametrize("arrays, words", [
    ({"joints": np.zeros((2, 6)), "object": "box", "code": np.zeros((2, 6))}, "joints has shape"),
    ({"joints": np.zeros((2, 7)), "object": "box"}, "code"),
    ({"joints": np.zeros((2, 7)), "object": "box", "code": np.zeros((3, 6))}, "code has shape"),
    ({"joints": np.zeros((2, 7)), "object": "box", "code": np.zeros((2, 6)), "source": "dream"}, "source"),
    ({"joints": np.zeros((1, 7)), "object": "box", "code": np.zeros((1, 6)), "colour": [1]}, "unknown field"),
    ({"joints": np.full((1, 7), np.nan), "object": "box", "code": np.zeros((1, 6))}, "finite"),
])
def test_bad_experience_arrays_are_refused(tmp_path, arrays, words):
    with pytest.raises(InputError, match=words):
        Store(tmp_path).add_experiences(arrays)
    assert not (tmp_path / "experiences").exists() or not list((tmp_path / "experiences").iterdir())


def _add_batches(root, worker, count):
    store = Store(root)
    rng = np.random.default_rng(worker)
    for i in range(count):
        arrays = experience_arrays(rng, 2)
        arrays["seed"] = np.full(2, worker * 1000 + i)
        store.add_experiences(arrays)


def test_concurrent_experience_writers_lose_nothing(tmp_path):
    workers = [FORK.Process(target=_add_batches, args=(tmp_path, w, 25)) for w in range(4)]
    for p in workers:
        p.start()
    for p in workers:
        p.join(60)
        assert p.exitcode == 0
    store = Store(tmp_path)
    assert len(store.experience_batches()) == 100
    seeds = store.load_experiences().seed
    assert sorted(set(seeds.tolist())) == sorted(w * 1000 + i for w in range(4) for i in range(25))
    assert len(seeds) == 200
    assert verify_store(tmp_path).sound


# ---------------------------------------------------------------- lock
def _hold_lock(root, ready, release):
    store = Store(root)
    with store.lock():
        ready.set()
        release.wait(30)


def test_lock_contention_names_the_holder_and_is_freed_when_it_exits(tmp_path):
    ready, release = FORK.Event(), FORK.Event()
    holder = FORK.Process(target=_hold_lock, args=(tmp_path, ready, release))
    holder.start()
    try:
        assert ready.wait(30)
        store = Store(tmp_path)
        with pytest.raises(LockedError) as caught:
            with store.lock():
                pass
        message = str(caught.value)
        assert f"pid {holder.pid}" in message and "LOCK" in message and "--wait" in message
        assert "\n" not in message
        with pytest.raises(LockedError, match="after waiting 0.2 s"):
            with store.lock(timeout=0.2):
                pass
    finally:
        release.set()
        holder.join(30)
    with store.lock():
        assert store.locked_by_me
        with store.lock():  # reentrant within one Store
            assert store.locked_by_me
        assert store.locked_by_me
    assert not store.locked_by_me


def test_a_killed_holder_leaves_no_stale_lock(tmp_path):
    ready, release = FORK.Event(), FORK.Event()
    holder = FORK.Process(target=_hold_lock, args=(tmp_path, ready, release))
    holder.start()
    assert ready.wait(30)
    os.kill(holder.pid, signal.SIGKILL)
    holder.join(30)
    with Store(tmp_path).lock():
        note = json.loads((tmp_path / "LOCK").read_text())
        assert note["pid"] == os.getpid() and note["since"].endswith("Z") and note["host"]


def test_waiting_for_the_lock_succeeds_once_it_is_released(tmp_path):
    ready, release = FORK.Event(), FORK.Event()
    holder = FORK.Process(target=_hold_lock, args=(tmp_path, ready, release))
    holder.start()
    assert ready.wait(30)
    release.set()  # the holder lets go while we poll
    with Store(tmp_path).lock(timeout=30) as store:
        assert store.locked_by_me
    holder.join(30)


# ---------------------------------------------------------------- verify and damage
def test_a_sound_store_verifies_and_describes(tmp_path):
    rng = np.random.default_rng(4)
    store = Store(tmp_path)
    write_chain(store, rng, 3)
    store.write_rstar({"w": np.ones(3)}, {"generation": 2}, store.experience_batches())
    store.cache_put("hfts-abc", {"x": np.arange(3)}, {"depth": 2})
    report = store.verify()
    assert report.sound and report.problems == []
    assert (report.generations, report.experience_batches, report.rstar_models, report.cache_files) == (3, 2, 1, 1)
    validate(report.to_record())
    document = describe_store(tmp_path)
    validate(document)
    assert len(document["files"]) == 7


def test_verify_catches_flipped_bytes(tmp_path):
    rng = np.random.default_rng(5)
    store = Store(tmp_path)
    write_chain(store, rng, 2)
    flip_dataset_bytes(tmp_path / "generations" / "gen-000001.h5", "manifold/samples")
    report = verify_store(tmp_path)
    assert not report.sound
    assert [p.path for p in report.errors] == [str(tmp_path / "generations" / "gen-000001.h5")]
    assert "content_sha256" in report.errors[0].message
    validate(report.to_record())


def test_a_file_is_hashed_once_per_process_and_damage_in_place_is_still_caught(tmp_path, monkeypatch):
    """A reader recomputes a file's digest the first time only; a write to the file in place
    (its ctime changes) or a new file under its name is hashed again; ``verify`` always hashes."""
    import gmctl.store.h5io as h5io

    rng = np.random.default_rng(7)
    store = Store(tmp_path)
    write_chain(store, rng, 3)
    hashed = []
    real = h5io.content_digest
    monkeypatch.setattr(h5io, "content_digest", lambda h5: hashed.append(os.path.basename(h5.filename)) or real(h5))
    batches = store.experience_batches()
    store.load_experiences()
    store.load_experiences()
    store.load_generation(2, eager=True)
    store.load_generation(2, eager=True)
    assert sorted(hashed) == sorted([f"{name}.h5" for name in batches] + ["gen-000002.h5"])
    path = tmp_path / "generations" / "gen-000002.h5"
    before = os.stat(path).st_ctime_ns
    flip_dataset_bytes(path, "manifold/samples")
    assert os.stat(path).st_ctime_ns != before  # what tells the reader the file changed
    with pytest.raises(StoreError, match="fails its checksum"):
        store.load_generation(2, eager=True)
    assert not verify_store(tmp_path).sound
    hashed.clear()
    store.load_experiences()
    assert hashed == []
    # the same bytes as a new file (a writer renames a new file over the old): hashed again
    batch = tmp_path / "experiences" / f"{batches[0]}.h5"
    copy = tmp_path / "copy.h5"
    copy.write_bytes(batch.read_bytes())
    os.replace(copy, batch)
    store.load_experiences()
    assert hashed == [batch.name]


def test_verify_catches_a_truncated_file(tmp_path):
    rng = np.random.default_rng(6)
    store = Store(tmp_path)
    write_chain(store, rng, 2)
    path = tmp_path / "generations" / "gen-000001.h5"
    os.truncate(path, path.stat().st_size // 2)
    report = verify_store(tmp_path)
    assert not report.sound and "damaged" in report.errors[0].message
    with pytest.raises(StoreError, match="gen-000001.h5 is damaged"):
        store.generations()


def test_verify_checks_lineage(tmp_path):
    rng = np.random.default_rng(7)
    store = Store(tmp_path)
    write_chain(store, rng, 3)
    # replace generation 0 by another (valid) file: generation 1's parent_sha256 no longer matches
    gen0 = tmp_path / "generations" / "gen-000000.h5"
    gen0.unlink()
    other = Store(tmp_path / "other")
    with other.lock():
        other.write_generation(generation_data(rng))
    os.rename(tmp_path / "other" / "generations" / "gen-000000.h5", gen0)
    messages = [p.line() for p in verify_store(tmp_path).errors]
    assert any("parent was replaced" in m and "gen-000001.h5" in m for m in messages), messages
    # a gap and a missing consumed batch
    (tmp_path / "generations" / "gen-000001.h5").unlink()
    for batch in store.experience_batches():
        (tmp_path / "experiences" / f"{batch}.h5").unlink()
    messages = " | ".join(p.line() for p in verify_store(tmp_path).errors)
    assert "generation(s) 1 missing" in messages
    assert "gen-000001.h5 is missing" in messages
    assert "consumed experience batch" in messages and "missing" in messages


def test_leftovers_and_strays_are_warnings_and_clean_removes_dead_ones(tmp_path):
    rng = np.random.default_rng(8)
    store = Store(tmp_path)
    write_chain(store, rng, 1)
    dead = tmp_path / "generations" / ".tmp-gen-000001.h5.999999999.0123abcd"
    live = tmp_path / "experiences" / f".tmp-x.h5.{os.getpid()}.0123abcd"
    for path in (dead, live):
        path.parent.mkdir(exist_ok=True)
        path.write_bytes(b"half a file")
    (tmp_path / "generations" / "notes.txt").write_text("hi")
    report = verify_store(tmp_path)
    assert report.sound and len(report.warnings) == 3
    assert [g.index for g in store.generations()] == [0]  # readers ignore them
    with pytest.raises(RuntimeError, match="writer lock"):
        store.clean()
    with store.lock():
        removed = store.clean()
    assert removed == [dead] and live.exists()


# ---------------------------------------------------------------- schema refusal
def _foreign(path):
    with h5py.File(path, "w") as h5:
        h5.create_dataset("data", data=np.arange(4))


def _future(path):
    def fill(h5):
        h5.attrs["schema"] = "gmctl.generation/99"
    write_h5_atomic(path, fill)


def _text(path):
    path.write_text("this is not HDF5\n")


@pytest.mark.parametrize("make, words", [
    (_foreign, "is not a gmctl file (no schema attribute); move it out of the store"),
    (_future, "has schema gmctl.generation/99, which gmctl"),
    (_text, "is not an HDF5 file"),
])
def test_foreign_unknown_and_non_hdf5_files_are_refused(tmp_path, make, words):
    path = tmp_path / "generations" / "gen-000000.h5"
    path.parent.mkdir(parents=True)
    make(path)
    store = Store(tmp_path)
    with pytest.raises(StoreError) as caught:
        store.generations()
    assert words in str(caught.value) and str(path) in str(caught.value)
    with pytest.raises(StoreError, match="gen-000000.h5"):
        store.latest_generation()
    report = verify_store(tmp_path)
    assert not report.sound and words in report.errors[0].message


def test_a_file_in_the_wrong_folder_is_refused(tmp_path):
    rng = np.random.default_rng(9)
    store = Store(tmp_path)
    batch = store.add_experiences(experience_arrays(rng))
    target = tmp_path / "generations" / "gen-000000.h5"
    target.parent.mkdir()
    os.link(tmp_path / "experiences" / f"{batch}.h5", target)
    with pytest.raises(StoreError, match="gmctl.experiences/1 file where a gmctl.generation/1 file belongs"):
        store.generations()


def test_store_path_must_be_a_folder(tmp_path):
    (tmp_path / "file").write_text("x")
    with pytest.raises(StoreError, match="not a store folder"):
        Store(tmp_path / "file")
    with pytest.raises(StoreError, match="no such folder"):
        verify_store(tmp_path / "missing")


# ---------------------------------------------------------------- digest, R*, cache, layout
def test_digest_covers_datasets_and_attributes(tmp_path):
    def make(name, value, attr):
        def fill(h5):
            h5.create_dataset("a/x", data=value)
            h5.attrs["note"] = attr
        return write_h5_atomic(tmp_path / name, fill)

    digests = {}
    for name, value, attr in [("1.h5", [1.0, 2.0], "n"), ("2.h5", [1.0, 2.0], "n"),
                              ("3.h5", [1.0, 2.5], "n"), ("4.h5", [1.0, 2.0], "m"),
                              ("5.h5", np.array([1, 2]), "n")]:
        with h5py.File(make(name, value, attr), "r") as h5:
            digests[name] = content_digest(h5)
    assert digests["1.h5"] == digests["2.h5"]
    assert len({digests[k] for k in ("1.h5", "3.h5", "4.h5", "5.h5")}) == 4


def test_rstar_versions_and_lineage(tmp_path):
    rng = np.random.default_rng(10)
    store = Store(tmp_path)
    assert store.latest_rstar() is None
    batch = store.add_experiences(experience_arrays(rng))
    first = store.write_rstar({"tree/a": np.arange(3)}, {"generation": 0, "note": "x"}, [batch])
    second = store.write_rstar({"tree/a": np.arange(4)}, {"generation": 1}, [batch])
    assert (first.name, second.name) == ("rstar-000001.h5", "rstar-000002.h5")
    latest = store.latest_rstar()
    assert latest.version == 2 and latest.batches == [batch] and latest.meta == {"generation": 1}
    np.testing.assert_array_equal(latest.arrays["tree/a"], np.arange(4))
    with pytest.raises(StoreError, match="not in"):
        store.write_rstar({"a": np.ones(1)}, {}, ["20990101T000000.000000Z-1-00000000"])


def test_cache_hits_misses_and_damage(tmp_path, monkeypatch):
    monkeypatch.delenv("GMCTL_CACHE")  # the store's own cache
    store = Store(tmp_path)
    assert store.cache_get("hfts-1") is None
    store.cache_put("hfts-1", {"levels/0": np.arange(5)}, {"depth": 3})
    entry = store.cache_get("hfts-1")
    np.testing.assert_array_equal(entry["levels/0"], np.arange(5))
    assert entry.meta == {"depth": 3}
    flip_dataset_bytes(store.cache_path("hfts-1"), "arrays/levels/0")
    assert store.cache_get("hfts-1") is None  # damaged: ignored
    assert verify_store(tmp_path).sound and verify_store(tmp_path).warnings  # cache damage only warns
    store.cache_path("hfts-1").write_text("garbage")
    assert store.cache_get("hfts-1") is None
    store.cache_put("hfts-1", {"levels/0": np.arange(2)}, {})  # rewritten
    np.testing.assert_array_equal(store.cache_get("hfts-1")["levels/0"], np.arange(2))
    with pytest.raises(InputError, match="cache key"):
        store.cache_get("../escape")


def test_stores_share_the_cache_named_by_gmctl_cache(tmp_path, monkeypatch):
    shared = tmp_path / "shared"
    monkeypatch.setenv("GMCTL_CACHE", str(shared))
    first, second = Store(tmp_path / "a"), Store(tmp_path / "b")
    first.cache_put("hfts-1", {"levels/0": np.arange(5)}, {"depth": 3})
    assert (shared / "hfts-1.h5").is_file() and first.cache_path("hfts-1").is_file()
    entry = second.cache_get("hfts-1")
    np.testing.assert_array_equal(entry["levels/0"], np.arange(5))
    assert entry.meta == {"depth": 3}
    assert second.cache_path("hfts-1").is_file()  # a copy: the store stays complete on its own
    (shared / "hfts-1.h5").unlink()
    np.testing.assert_array_equal(second.cache_get("hfts-1")["levels/0"], np.arange(5))
    first.cache_put("hfts-2", {"levels/0": np.arange(3)}, {})
    flip_dataset_bytes(shared / "hfts-2.h5", "arrays/levels/0")
    assert Store(tmp_path / "c").cache_get("hfts-2") is None  # damaged: a miss
    assert not Store(tmp_path / "c").cache_path("hfts-2").exists()
    monkeypatch.setenv("GMCTL_CACHE", "")
    Store(tmp_path / "d").cache_put("hfts-3", {"levels/0": np.arange(3)}, {})
    assert not (shared / "hfts-3.h5").exists()  # empty: no shared cache


def test_the_shared_cache_is_never_used_through_a_link(tmp_path, monkeypatch, caplog):
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    (tmp_path / "linked").symlink_to(elsewhere, target_is_directory=True)
    monkeypatch.setenv("GMCTL_CACHE", str(tmp_path / "linked"))
    store = Store(tmp_path / "a")
    with caplog.at_level(logging.WARNING, logger="gmctl.store"):
        for key in ("hfts-1", "hfts-3"):  # cached in the store only, said once
            store.cache_put(key, {"levels/0": np.arange(5)}, {})
    assert list(elsewhere.iterdir()) == [] and store.cache_path("hfts-1").is_file()
    (warning,) = [r.getMessage() for r in caplog.records if "shared cache" in r.getMessage()]
    assert f"GMCTL_CACHE={tmp_path / 'linked'} is a symbolic link" in warning
    SharedCache(elsewhere).put("hfts-2", {"levels/0": np.arange(4)}, {})
    assert Store(tmp_path / "b").cache_get("hfts-2") is None  # not read through the folder's link
    # a file that is a link, in a real shared folder: neither read nor written through
    real = tmp_path / "real"
    real.mkdir()
    precious = elsewhere / "hfts-2.h5"
    before = precious.read_bytes()
    (real / "hfts-2.h5").symlink_to(precious)
    monkeypatch.setenv("GMCTL_CACHE", str(real))
    store = Store(tmp_path / "c")
    assert store.cache_get("hfts-2") is None
    store.cache_put("hfts-2", {"levels/0": np.arange(9)}, {})
    assert precious.read_bytes() == before and (real / "hfts-2.h5").is_symlink()
    np.testing.assert_array_equal(store.cache_get("hfts-2")["levels/0"], np.arange(9))
    # a file in the folder's place: nothing written, the file kept
    (tmp_path / "afile").write_text("precious")
    monkeypatch.setenv("GMCTL_CACHE", str(tmp_path / "afile"))
    with caplog.at_level(logging.WARNING, logger="gmctl.store"):
        Store(tmp_path / "d").cache_put("hfts-4", {"levels/0": np.arange(2)}, {})
    assert (tmp_path / "afile").read_text() == "precious" and Store(tmp_path / "d").cache_get("hfts-4") is not None
    assert any("is a file, not a folder" in r.getMessage() for r in caplog.records)


def test_open_checked_turns_read_failures_into_store_errors(tmp_path):
    rng = np.random.default_rng(11)
    store = Store(tmp_path)
    write_chain(store, rng, 1)
    with pytest.raises(StoreError, match="is damaged"):
        with open_checked(tmp_path / "generations" / "gen-000000.h5", GENERATION_SCHEMA) as h5:
            h5["no/such/dataset"]
