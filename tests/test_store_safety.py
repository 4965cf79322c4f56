"""Store safety: nothing outside the store is touched, damaged files are never used.

The issue's unsafe cases: a ``LOCK`` that is a link, a parent generation or batch whose checksum
fails, and layouts broken by a file, folder or link where gmctl expects something else.
"""

from __future__ import annotations

import os
import shutil

import h5py
import pytest
from helpers import assert_clean_error, copy_small_store, run_cli
from test_dream import SMALL, experiences

from gmctl.errors import EXIT_INPUT, EXIT_STORE, StoreError
from gmctl.store import Store


def flip_bytes(path, dataset="manifold/samples"):
    """Overwrite four bytes inside a dataset: the file still opens, its checksum fails."""
    with h5py.File(path, "r") as h5:
        offset = h5[dataset].id.get_offset()
    with open(path, "r+b") as fh:
        fh.seek(offset + 8)
        fh.write(b"\x00\x01\x02\x03")


def snapshot(root):
    """Every file under ``root`` with its size and mtime (what a command may not change; the
    lock file's note changes while a writer holds it)."""
    return {str(p.relative_to(root)): (p.lstat().st_size, p.lstat().st_mtime_ns)
            for p in sorted(root.rglob("*")) if p.name != "LOCK"}


@pytest.fixture(scope="module")
def dreamt_template(tmp_path_factory):
    """Generation 0 (``gmctl dream`` with SMALL) and one pending batch of 40 experiences, made once
    per module: ``dreamt_store`` copies it."""
    root = tmp_path_factory.mktemp("dreamt") / "s"
    assert run_cli(["dream", "--store", root, *SMALL]).exit_code == 0
    Store(root).add_experiences(experiences(40))
    return root


@pytest.fixture
def dreamt_store(tmp_path, dreamt_template):
    """Generation 0 and one pending batch of 40 experiences (a fresh copy for every test)."""
    return copy_small_store(dreamt_template, tmp_path / "s")


# ---------------------------------------------------------------- the lock
@pytest.mark.parametrize("command", [["store", "clean"], ["dream", *SMALL]])
def test_a_lock_that_is_a_symlink_is_refused_and_its_target_untouched(cli, tmp_path, command):
    root = tmp_path / "s"
    root.mkdir()
    precious = tmp_path / "precious.txt"
    precious.write_text("precious\n")
    os.symlink(precious, root / "LOCK")
    result = cli([*command, "--store", root])
    assert_clean_error(result, EXIT_STORE, "LOCK", "symbolic link")
    assert precious.read_text() == "precious\n"
    assert not (root / "generations").exists()


def test_a_lock_with_a_second_name_is_refused(cli, tmp_path):
    root = tmp_path / "s"
    root.mkdir()
    precious = tmp_path / "precious.txt"
    precious.write_text("precious\n")
    os.link(precious, root / "LOCK")
    result = cli(["store", "clean", "--store", root])
    assert_clean_error(result, EXIT_STORE, "LOCK", "hard link")
    assert precious.read_text() == "precious\n"


def test_the_lock_file_is_never_truncated_and_names_no_one_after_release(tmp_path):
    store = Store(tmp_path)
    with store.lock():
        held = (tmp_path / "LOCK").read_text()
        assert '"pid"' in held
    after = (tmp_path / "LOCK").read_text()
    assert len(after) == len(held) and after.strip() == ""


# ---------------------------------------------------------------- damaged files are never used
def test_dream_refuses_a_parent_whose_checksum_fails(cli, dreamt_store):
    flip_bytes(dreamt_store / "generations" / "gen-000000.h5")
    before = snapshot(dreamt_store)
    result = cli(["dream", "--store", dreamt_store, *SMALL])
    assert_clean_error(result, EXIT_STORE, "gen-000000.h5", "checksum", "gmctl store verify")
    assert snapshot(dreamt_store) == before


def test_dream_refuses_a_pending_batch_whose_checksum_fails(cli, dreamt_store):
    (batch,) = sorted((dreamt_store / "experiences").glob("*.h5"))
    flip_bytes(batch, "joints")
    before = snapshot(dreamt_store)
    result = cli(["dream", "--store", dreamt_store, *SMALL])
    assert_clean_error(result, EXIT_STORE, batch.name, "checksum")
    assert snapshot(dreamt_store) == before


def test_plan_refuses_a_generation_whose_checksum_fails(cli, dreamt_store):
    flip_bytes(dreamt_store / "generations" / "gen-000000.h5", "forest/leaf_a_inv")
    result = cli(["plan", "--object", "box", "-n", "1", "--store", dreamt_store])
    assert_clean_error(result, EXIT_STORE, "gen-000000.h5", "checksum")
    assert result.stdout == ""


def test_a_generation_is_checked_once_then_read_from_memory(dreamt_store):
    generation = Store(dreamt_store).latest_generation()
    samples = generation.samples
    flip_bytes(generation.path)  # damage after the first (checked) read is not re-read
    assert generation.samples is samples
    with pytest.raises(StoreError, match="checksum"):
        _ = Store(dreamt_store).latest_generation().holdout   # reading the holdout checks the file


def test_a_damaged_evaluation_is_never_read(cli, dreamt_store, tmp_path):
    """An evaluation's records feed Fig. 7-9 and tell ``evolve`` what it need not evaluate again:
    a file whose records were changed in place fails its checksum wherever it is read."""
    store = Store(dreamt_store)
    settings = {"grasps": 1, "seed": 0}
    path = store.write_evaluation("epsilon", 0, settings, [{"object": {"name": "box"}, "error_before_m": 0.01}])
    assert store.find_evaluation("epsilon", 0, settings).records[0]["error_before_m"] == 0.01
    with h5py.File(path, "r+") as h5:  # a better epsilon, written over the recorded one
        h5.attrs["records"] = h5.attrs["records"].replace("0.01", "0.001")
    for read in (lambda: Store(dreamt_store).evaluations("epsilon"),
                 lambda: Store(dreamt_store).find_evaluation("epsilon", 0, settings)):
        with pytest.raises(StoreError, match="checksum"):
            read()
    stores = tmp_path / "stores"
    stores.mkdir()
    shutil.copytree(dreamt_store, stores / "balanced")
    result = cli(["report", "--paper", tmp_path / "out", "--stores", stores])
    assert_clean_error(result, EXIT_STORE, path.name, "checksum", "gmctl store verify")
    assert not (tmp_path / "out").exists()


# ---------------------------------------------------------------- broken layouts, before any work
def _file_named_generations(root):
    root.mkdir()
    (root / "generations").write_text("not a folder")


def _folder_named_like_a_generation(root, gen0):
    (root / "generations" / "gen-000001.h5").mkdir()


def _link_named_like_a_generation(root, gen0):
    os.symlink(gen0, root / "generations" / "gen-000001.h5")


def _gap_in_generation_numbers(root, gen0):
    os.link(gen0, root / "generations" / "gen-000002.h5")


@pytest.mark.parametrize("command", [["plan", "--object", "box", "-n", "1"], ["dream", *SMALL]])
def test_a_file_where_the_generations_folder_belongs(cli, tmp_path, command):
    root = tmp_path / "s"
    _file_named_generations(root)
    result = cli([*command, "--store", root])
    assert_clean_error(result, EXIT_STORE, "generations", "is a file where gmctl needs a folder")
    assert sorted(p.name for p in root.iterdir()) in (["generations"], ["LOCK", "generations"])


@pytest.mark.parametrize("damage, words", [
    (_folder_named_like_a_generation, ["gen-000001.h5", "not a plain file"]),
    (_link_named_like_a_generation, ["gen-000001.h5", "symbolic link"]),
    (_gap_in_generation_numbers, ["generation 1 is missing"]),
])
@pytest.mark.parametrize("command", [["plan", "--object", "box", "-n", "1"], ["dream", *SMALL]])
def test_broken_generation_layouts_exit_4_with_the_cause(cli, dreamt_store, tmp_path, damage, words, command):
    outside = tmp_path / "outside.h5"
    gen0 = dreamt_store / "generations" / "gen-000000.h5"
    outside.write_bytes(gen0.read_bytes())
    damage(dreamt_store, outside)
    before = snapshot(dreamt_store)
    result = cli([*command, "--store", dreamt_store])
    assert_clean_error(result, EXIT_STORE, *words)
    assert snapshot(dreamt_store) == before
    assert "ignored the lock" not in result.stderr
    verify = cli(["store", "verify", "--store", dreamt_store])
    assert verify.exit_code == EXIT_STORE


def test_nothing_is_written_through_a_linked_experiences_folder(cli, dreamt_store, tmp_path):
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    (dreamt_store / "experiences").rename(tmp_path / "moved")
    os.symlink(elsewhere, dreamt_store / "experiences")
    result = cli(["experience", "add", "--store", dreamt_store, "-"],
                 input='{"joints": [0.5, 0, 0.3, 0, 0.3, 0, 0.3], "object": "box"}\n')
    assert_clean_error(result, EXIT_STORE, "symbolic link")
    assert list(elsewhere.iterdir()) == []


def test_a_store_under_a_file_is_a_clean_error(cli, tmp_path):
    (tmp_path / "file").write_text("x")
    result = cli(["experience", "add", "--store", tmp_path / "file" / "s", "-"],
                 input='{"joints": [0.5, 0, 0.3, 0, 0.3, 0, 0.3], "object": "box"}\n')
    assert_clean_error(result, EXIT_INPUT, "--store")


# ---------------------------------------------------------------- the shared cache (GMCTL_CACHE)
@pytest.mark.parametrize("kind", ["link", "file"])
def test_a_shared_cache_that_is_a_link_or_a_file_is_not_written(cli, dreamt_store, tmp_path, monkeypatch, kind):
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    shared = tmp_path / "shared"
    if kind == "link":
        shared.symlink_to(elsewhere, target_is_directory=True)
    else:
        shared.write_text("precious\n")
    monkeypatch.setenv("GMCTL_CACHE", str(shared))
    result = cli(["plan", "--object", "box", "-n", "1", "--iterations", "5", "--attempts", "1",
                  "--store", dreamt_store])
    assert result.exit_code in (0, 1), result.stderr
    warnings = [line for line in result.stderr.splitlines() if "GMCTL_CACHE" in line]
    assert len(warnings) == 1 and warnings[0].startswith("gmctl: warning: the shared cache is not written to")
    assert list(elsewhere.iterdir()) == []
    assert kind == "link" or shared.read_text() == "precious\n"
    assert sorted(p.name.split("-")[0] for p in (dreamt_store / "cache").glob("*.h5")) == ["hfts", "q1table"]
