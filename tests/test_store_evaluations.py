"""The evaluations/ kind of the store: immutable evaluation files, listed, verified, described."""

from __future__ import annotations

import shutil

import numpy as np
import pytest
from test_store import write_chain

from gmctl.errors import InputError
from gmctl.schemas import validate
from gmctl.store import Store, describe_store

SETTINGS = {"grasps": 3, "seed": 0, "objects": ["box"]}
RECORDS = [{"schema": "gmctl.evaluation/1", "object": {"name": "box"}, "error_before_m": {"mean": 0.004}}]


def test_written_once_found_by_settings_and_listed(tmp_path):
    store = Store(tmp_path)
    write_chain(store, np.random.default_rng(1), 3)
    path = store.write_evaluation("epsilon", 2, SETTINGS, RECORDS)
    assert path.name.startswith("epsilon-000002-") and path.parent.name == "evaluations"
    found = store.find_evaluation("epsilon", 2, SETTINGS)
    assert found.records == RECORDS and found.settings == SETTINGS and found.generation == 2
    assert store.find_evaluation("epsilon", 2, {**SETTINGS, "grasps": 4}) is None  # other settings, no file
    stamp = path.stat().st_mtime_ns
    assert store.write_evaluation("epsilon", 2, SETTINGS, [{"other": 1}]) == path  # never rewritten
    assert path.stat().st_mtime_ns == stamp and store.find_evaluation("epsilon", 2, SETTINGS).records == RECORDS
    store.write_evaluation("epsilon", 0, SETTINGS, RECORDS)
    store.write_evaluation("rstar", 2, SETTINGS, [])
    assert [(e.kind, e.generation) for e in store.evaluations()] == [("epsilon", 0), ("epsilon", 2), ("rstar", 2)]
    assert [e.generation for e in store.evaluations("epsilon")] == [0, 2]
    report = store.verify()
    assert report.sound and report.evaluations == 3
    validate(report.to_record())
    document = describe_store(tmp_path)
    validate(document)
    assert sum(f["schema"] == "gmctl.evaluations/1" for f in document["files"]) == 3


def test_bad_kind_or_generation_is_refused(tmp_path):
    store = Store(tmp_path)
    with pytest.raises(InputError, match="unknown evaluation kind"):
        store.write_evaluation("speed", 0, SETTINGS, RECORDS)
    with pytest.raises(InputError, match=">= 0"):
        store.write_evaluation("epsilon", -1, SETTINGS, RECORDS)


def test_verify_catches_a_renamed_file_and_a_missing_generation(tmp_path):
    store = Store(tmp_path)
    write_chain(store, np.random.default_rng(2), 2)
    path = store.write_evaluation("epsilon", 1, SETTINGS, RECORDS)
    shutil.copy(path, path.with_name(path.name.replace("-000001-", "-000000-")))
    report = store.verify()
    assert not report.sound and any("its name says otherwise" in p.message for p in report.errors)
    orphan = Store(tmp_path / "o")
    write_chain(orphan, np.random.default_rng(3), 1)
    orphan.write_evaluation("epsilon", 5, SETTINGS, RECORDS)
    assert any("generation 5, which is not in the store" in p.message for p in orphan.verify().errors)
