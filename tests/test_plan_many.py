"""Many objects in one ``gmctl plan`` call, ``--jobs``, and distinct grasps."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import assert_clean_error, copy_small_store, run_cli

from gmctl.errors import EXIT_FAILURE, EXIT_INPUT, InputError
from gmctl.objects import load_object
from gmctl.planner.hfts import HftsParams
from gmctl.planner.plan import plan_grasps, triple_key
from gmctl.schemas import validate
from gmctl.workflow.plan_many import ObjectSpec, read_object_list


@pytest.fixture(scope="module")
def store(tmp_path_factory, small_store_template):
    """Generation 0 of ``gmctl dream`` with conftest.SMALL_DREAM (the session's, copied)."""
    return copy_small_store(small_store_template, tmp_path_factory.mktemp("many") / "store")


def untimed(records):
    return [{k: v for k, v in r.items() if k not in ("time_s", "timings")} for r in records]


def contact_set(record) -> tuple:
    """The contact triple up to the fingers' order."""
    return tuple(sorted(tuple(np.round(p, 9)) for p in record["positions"]))


def test_the_object_list_is_read_with_scales_and_comments(tmp_path):
    mesh = tmp_path / "part.stl"
    load_object("box").mesh.export(mesh)
    listing = tmp_path / "objects.txt"
    listing.write_text("# objects for tonight\nbox\n\npen   # the thin one\npart.stl 0.5\n")
    assert read_object_list(listing) == [ObjectSpec("box"), ObjectSpec("pen"), ObjectSpec(str(mesh), 0.5)]
    listing.write_text("\ufeffbox\npen\n", encoding="utf-8")  # Notepad's byte order mark: not part of a name
    assert read_object_list(listing) == [ObjectSpec("box"), ObjectSpec("pen")]


@pytest.mark.parametrize("text, words", [("box 1 2\n", "objects.txt:1"), ("box\npen x\n", "objects.txt:2"),
                                         ("pen -1\n", "positive"), ("# nothing\n", "names no object")])
def test_a_bad_object_list_names_its_line(tmp_path, text, words):
    listing = tmp_path / "objects.txt"
    listing.write_text(text)
    with pytest.raises(InputError, match=words):
        read_object_list(listing)


def test_several_objects_come_object_by_object(store):
    result = run_cli(["plan", "--object", "box", "--object", "pen", "-n", "3", "--store", store, "--jobs", "1"])
    assert result.exit_code in (0, EXIT_FAILURE), result.stderr
    records = result.ndjson()
    assert [r["object"]["name"] for r in records] == ["box"] * 3 + ["pen"] * 3
    for record in records:
        validate(record)
    assert "valid grasps on box" in result.stderr and "valid grasps on pen" in result.stderr


def test_jobs_give_the_same_records_as_one_process(store, tmp_path):
    listing = tmp_path / "objects.txt"
    listing.write_text("rivella\nbox\n")
    args = ["plan", "--objects-from", listing, "--object", "pen", "-n", "2", "--store", store]
    one = run_cli([*args, "--jobs", "1"])
    two = run_cli([*args, "--jobs", "2"])
    assert one.exit_code == two.exit_code, (one.stderr, two.stderr)
    assert [r["object"]["name"] for r in two.ndjson()] == ["pen", "pen", "rivella", "rivella", "box", "box"]
    assert untimed(two.ndjson()) == untimed(one.ndjson())


def test_a_bad_object_among_several_fails_before_planning(store):
    result = run_cli(["plan", "--object", "box", "--object", "no_such_thing", "-n", "1", "--store", store])
    assert_clean_error(result, EXIT_INPUT, "no_such_thing")
    assert result.stdout == ""


def test_zero_grasps_plan_nothing_and_bootstrap_no_store(tmp_path):
    """``-n 0`` asks for nothing: no record, no bootstrap of an empty store (10 s of work), and no
    made-up generation in the summary; a bad object is still refused."""
    result = run_cli(["plan", "--object", "box", "--object", "pen", "-n", "0", "--store", tmp_path / "s"])
    assert result.exit_code == 0, result.stderr
    assert result.stdout == "" and not (tmp_path / "s").exists()
    assert result.stderr.splitlines() == ["gmctl plan: -n 0: nothing planned on 2 object(s)"]
    result = run_cli(["plan", "--object", "no_such_thing", "-n", "0", "--store", tmp_path / "s"])
    assert_clean_error(result, EXIT_INPUT, "no_such_thing")


def test_the_issue_case_rivella_kdtree_gives_ten_distinct_grasps(store):
    args = ["plan", "--object", "rivella", "-n", "10", "--heuristic", "kdtree", "--store", store]
    distinct = run_cli(args).ndjson()
    repeated = run_cli([*args, "--allow-duplicates"]).ndjson()
    assert len(distinct) == 10 and len({contact_set(r) for r in distinct}) == 10
    # without the check, the same call repeats grasps (the issue): the test would catch a regression
    assert len({contact_set(r) for r in repeated}) < 10


def test_fewer_distinct_grasps_than_exist_are_returned_as_they_are(box, forest):
    """A hierarchy of 4 leaves has at most 20 contact triples (up to order): asking 30 gives fewer."""
    coarse = HftsParams(branching=(2, 2))
    records = list(plan_grasps(box, forest, "forest", 30, 0, params=coarse, iterations=5, attempts=3, distinct=True))
    assert 0 < len(records) < 30
    assert len({contact_set(r) for r in records}) == len(records)
    indices = [r["index"] for r in records]
    assert indices == sorted(indices) and len(set(indices)) == len(indices)
    # the same call gives the same records; with duplicates allowed all 30 come back
    again = list(plan_grasps(box, forest, "forest", 30, 0, params=coarse, iterations=5, attempts=3, distinct=True))
    assert untimed(again) == untimed(records)
    assert len(list(plan_grasps(box, forest, "forest", 30, 0, params=coarse, iterations=5, attempts=3))) == 30


def test_triples_are_the_same_in_any_finger_order():
    assert triple_key([5, 2, 9]) == triple_key([9, 5, 2]) == (2, 5, 9)
    assert triple_key([5, 2, 9]) != triple_key([5, 2, 8])
