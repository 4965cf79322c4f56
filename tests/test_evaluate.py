"""Evaluation of the heuristics by planning (P.2-P.4 in gmctl report --evaluate)."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import assert_clean_error, assert_integer_generation_ticks, copy_small_store, run_cli
from test_dream import SMALL, experiences

from gmctl.errors import EXIT_INPUT, EXIT_INSUFFICIENT, EXIT_USAGE, InputError
from gmctl.report import evaluate as evaluation
from gmctl.report.evaluate import (
    Evaluator,
    GraspOutcomes,
    evaluate_generation,
    parse_generations,
    summarise,
)
from gmctl.report.paper_verdicts import NO_INTRODUCTION, p2_p3_verdicts, p4_verdict
from gmctl.report.properties import evaluation_properties
from gmctl.schemas import validate
from gmctl.store import Store

OBJECTS = ["rivella", "box", "ball"]
GRASPS = 2
#: Short searches (the defaults, 40 iterations and 10 attempts, plan 3-5 times longer): what is
#: tested is the evaluation's bookkeeping, not the planner.
SEARCH = {"iterations": 10, "attempts": 2}
SEARCH_CLI = ["--iterations", "10", "--attempts", "2"]


def _without_times(records):
    """The records without their timings (the summary's and the per-grasp ones)."""
    return [{k: ({n: x for n, x in v.items() if n != "time_s"} if k == "values" else v)
             for k, v in r.items() if k != "time_s"} for r in records]


@pytest.fixture(scope="module")
def store_dir(tmp_path_factory, small_store_template):
    """Generation 0; 1 after experiences on rivella and box; 2 after ones adding ball; an R*."""
    from gmctl.objects import load_object

    path = copy_small_store(small_store_template, tmp_path_factory.mktemp("evaluate") / "s")
    store = Store(path)
    hashes = {name: load_object(name).mesh_hash for name in ("rivella", "box")}
    first = experiences(60, seed=1)
    first["mesh_hash"] = np.array([hashes[o] for o in first["object"]])
    # r as real grasps on rivella and box have it (contacts around the object: 0-6 cm), so that
    # R* covers objects of their size by its data and not rivella_big (r beyond 10 cm)
    first["r"] = np.random.default_rng(3).uniform(0.0, 0.06, 60)
    store.add_experiences(first, source="import")
    assert run_cli(["dream", "--store", path, *SMALL, "--seed", "1"]).exit_code == 0
    second = experiences(60, seed=2)
    second["object"] = np.where(np.arange(60) % 3 == 0, "ball", second["object"])  # a new object
    store.add_experiences(second, source="import")
    assert run_cli(["dream", "--store", path, *SMALL, "--seed", "2"]).exit_code == 0
    assert run_cli(["train", "--store", path]).exit_code == 0
    return path


@pytest.fixture
def bare_store(tmp_path, small_store_template):
    """Generation 0 only, no R*."""
    return copy_small_store(small_store_template, tmp_path / "b")


# ------------------------------------------------------------------ the summary
def test_summary_of_known_outcomes():
    outcomes = GraspOutcomes(error_before_m=np.array([0.01, 0.02, 0.03, 0.06]),
                             error_after_m=np.array([0.001, 0.001, 0.002, 0.004]),
                             quality=np.array([0.1, 0.3, 9.0, 0.2]), valid=np.array([True, True, False, True]),
                             attempts=np.array([1, 2, 10, 3]), time_s=np.array([0.1, 0.2, 0.3, 1.0]))
    summary = summarise(outcomes)
    assert summary["valid"] == 3 and summary["valid_share"] == 0.75
    assert summary["error_before_m"] == {"mean": pytest.approx(0.03), "std": pytest.approx(np.std([1, 2, 3, 6]) / 100),
                                         "n": 4}
    # Q1 only over the valid grasps: the invalid grasp's 9.0 does not count
    assert summary["quality"]["mean"] == pytest.approx(0.2) and summary["quality"]["n"] == 3
    assert summary["attempts_mean"] == 4.0
    assert summary["time_s"]["median"] == pytest.approx(0.25)
    assert summary["time_s"]["p90"] == pytest.approx(np.percentile([0.1, 0.2, 0.3, 1.0], 90))
    none_valid = summarise(GraspOutcomes(**{**outcomes.__dict__, "valid": np.zeros(4, bool)}))
    assert none_valid["quality"] == {"mean": None, "std": None, "n": 0} and none_valid["valid_share"] == 0.0


def test_cached_arrays_of_the_wrong_size_are_refused():
    outcomes = GraspOutcomes.from_records([{"error_before_m": 0.01, "error_after_m": 0.001, "quality": 0.2,
                                            "valid": True, "attempts": 1, "time_s": 0.1}])
    assert summarise(GraspOutcomes.from_arrays(outcomes.to_arrays(), 1)) == summarise(outcomes)
    assert GraspOutcomes.from_arrays(outcomes.to_arrays(), 2) is None
    assert GraspOutcomes.from_arrays({"error_before_m": np.zeros(1)}, 1) is None


# ------------------------------------------------------------------ planning and the cache
def test_records_validate_and_agree_with_the_planner(store_dir, monkeypatch):
    seen = []
    real = evaluation.plan_grasps

    def spy(*args, **kwargs):
        records = list(real(*args, **kwargs))
        seen.append(records)
        return records

    monkeypatch.setattr(evaluation, "plan_grasps", spy)
    records = evaluate_generation(Store(store_dir), 1, ["box"], GRASPS, **SEARCH, seed=11)
    assert [(r["object"]["name"], r["heuristic"]) for r in records] == [("box", "forest"), ("box", "kdtree")]
    for record, planned in zip(records, seen, strict=True):
        validate(record)
        assert record["generation"] == 1 and record["grasps"] == GRASPS and record["seed"] == 11
        assert all(p["seed"] == 11 for p in planned)
        errors = [p["error_before_m"] for p in planned]
        assert record["error_before_m"]["mean"] == pytest.approx(np.mean(errors))
        assert record["valid"] == sum(p["valid"] for p in planned)
        assert record["attempts_mean"] == pytest.approx(np.mean([p["attempts"] for p in planned]))
        assert 0 < record["error_before_m"]["mean"] < 0.1


def test_second_evaluation_reads_the_cache_and_never_plans(store_dir, monkeypatch):
    store = Store(store_dir)
    first = evaluate_generation(store, 0, ["rivella"], GRASPS, **SEARCH, seed=21)

    def refuse(*args, **kwargs):
        raise AssertionError("planned although the evaluation is cached")

    monkeypatch.setattr(evaluation, "plan_grasps", refuse)
    assert evaluate_generation(store, 0, ["rivella"], GRASPS, **SEARCH, seed=21) == first
    with pytest.raises(AssertionError, match="planned although"):  # another seed is another evaluation
        evaluate_generation(store, 0, ["rivella"], GRASPS, **SEARCH, seed=22)


def test_damaged_cache_entry_is_planned_again(store_dir, monkeypatch):
    monkeypatch.delenv("GMCTL_CACHE")  # the store's own cache
    store = Store(store_dir)
    first = evaluate_generation(store, 0, ["box"], GRASPS, **SEARCH, seed=31, heuristics=("forest",))
    entries = sorted((store_dir / "cache").glob("evaluation-*.h5"), key=lambda p: p.stat().st_mtime)
    newest = entries[-1]
    newest.write_bytes(newest.read_bytes()[:200] + b"damaged")
    calls = []
    real = evaluation.plan_grasps
    monkeypatch.setattr(evaluation, "plan_grasps", lambda *a, **k: calls.append(1) or real(*a, **k))
    again = evaluate_generation(store, 0, ["box"], GRASPS, **SEARCH, seed=31, heuristics=("forest",))
    assert calls == [1]
    assert _without_times(again) == _without_times(first)
    calls.clear()
    assert evaluate_generation(store, 0, ["box"], GRASPS, **SEARCH, seed=31, heuristics=("forest",)) == again
    assert calls == []  # rewritten, so read again


def test_same_seed_same_records(store_dir):
    store = Store(store_dir)
    runs = [evaluate_generation(store, 2, ["rivella"], GRASPS, **SEARCH, seed=41,
                                evaluator=Evaluator(store, GRASPS, 41, **SEARCH, use_cache=False)) for _ in range(2)]
    assert _without_times(runs[0]) == _without_times(runs[1])
    other = evaluate_generation(store, 2, ["rivella"], GRASPS, **SEARCH, seed=42,
                                evaluator=Evaluator(store, GRASPS, 42, **SEARCH, use_cache=False))
    assert other[0]["error_before_m"] != runs[0][0]["error_before_m"]


def test_kdtree_is_planned_once_for_all_generations(store_dir, monkeypatch):
    store = Store(store_dir)
    kinds = []
    real = evaluation.plan_grasps
    monkeypatch.setattr(evaluation, "plan_grasps", lambda obj, h, kind, *a, **k: kinds.append(kind) or
                        real(obj, h, kind, *a, **k))
    evaluator = Evaluator(store, GRASPS, 51, **SEARCH)
    records = [evaluate_generation(store, g, ["ball"], evaluator=evaluator)[1] for g in (0, 1, 2)]
    assert sorted(kinds) == ["forest"] * 3 + ["kdtree"]
    assert [r["generation"] for r in records] == [0, 1, 2]
    assert len({str(_without_times([r])[0]["error_before_m"]) for r in records}) == 1


def test_rstar_on_known_and_unknown_objects(store_dir):
    store = Store(store_dir)
    records = evaluate_generation(store, 2, ["rivella", "rivella_big"], GRASPS, **SEARCH, seed=61,
                                  heuristics=("forest", "rstar"))
    by = {(r["object"]["name"], r["heuristic"]): r for r in records}
    for record in records:
        validate(record)
    known = by[("rivella", "rstar")]
    assert not known["fallback"] and known["heuristic_used"] == "rstar" and known["rstar_version"] == 1
    fallback = by[("rivella_big", "rstar")]
    assert fallback["fallback"] and fallback["heuristic_used"] == "forest"
    # the fallback plans what the planner plans: R's grasps
    assert fallback["error_before_m"] == by[("rivella_big", "forest")]["error_before_m"]


def test_rstar_without_a_model_is_insufficient_data(bare_store):
    from gmctl.errors import InsufficientDataError

    with pytest.raises(InsufficientDataError, match="gmctl train"):
        evaluate_generation(Store(bare_store), 0, ["box"], GRASPS, heuristics=("forest", "rstar"))


def test_bad_arguments(bare_store):
    store = Store(bare_store)
    with pytest.raises(InputError, match="no generation 4"):
        evaluate_generation(store, 4, ["box"], GRASPS)
    with pytest.raises(InputError, match="grasps"):
        evaluate_generation(store, 0, ["box"], 0)
    with pytest.raises(InputError, match="unknown heuristic"):
        evaluate_generation(store, 0, ["box"], GRASPS, heuristics=("magic",))


def test_parse_generations():
    available = [0, 1, 2, 5, 10, 20]
    assert parse_generations("all", available) == available
    assert parse_generations("last", available) == [20]
    assert parse_generations("0,5, 10", available) == [0, 5, 10]
    assert parse_generations("0-20:10", available) == [0, 10, 20]
    assert parse_generations("1-5", available) == [1, 2, 5]
    for bad in ("three", "5-1", "0-10:0"):
        with pytest.raises(InputError, match="expected all, last"):
            parse_generations(bad, available)
    with pytest.raises(InputError, match="no generation 7"):
        parse_generations("0,7", available)


# ------------------------------------------------------------------ verdicts
def _record(generation, name, kind, error, quality=0.2, time_s=0.5, fallback=False, spread=0.0, n=2, seed=0):
    """An evaluation record of n grasps around the given means (spread: relative sd of the values)."""
    noise = np.random.default_rng([generation, seed]).standard_normal((3, n)) * spread if spread else np.zeros((3, n))
    values = {"error_before_m": (error * (1 + noise[0])).tolist(), "quality": (quality * (1 + noise[1])).tolist(),
              "time_s": (time_s * (1 + noise[2])).tolist()}
    return {"generation": generation, "object": {"name": name, "mesh_hash": "0" * 64}, "heuristic": kind,
            "fallback": fallback, "error_before_m": {"mean": float(np.mean(values["error_before_m"])), "std": 0.0, "n": n},
            "quality": {"mean": float(np.mean(values["quality"])), "std": 0.0, "n": n},
            "time_s": {"mean": time_s, "std": 0.0, "median": time_s, "p90": time_s}, "values": values}


def test_the_rstar_figure_says_which_bars_are_missing_and_why():
    """A Q bar is missing when no grasp was valid (Q exists only for valid grasps): the figure says so."""
    from gmctl.report.plots import evaluation_figures

    records = [_record(1, "box", "forest", 0.003), _record(1, "box", "rstar", 0.002),
               _record(1, "key", "forest", 0.004), _record(1, "key", "rstar", 0.009)]
    records[3]["quality"] = {"mean": None, "std": None, "n": 0}  # R* planned no valid key grasp
    figure = evaluation_figures(records, {"introductions": []})["rstar_vs_r.png"]
    err, quality, time = figure.axes
    notes = [(text.get_text(), text.xy[0]) for text in quality.texts]
    assert notes == [("no valid grasp", pytest.approx(1.2))]  # key (x = 1), the R* bar (+0.2)
    low, high = quality.get_xlim()
    assert low < -0.2 and 1.2 < high  # every bar's slot in view, the missing one too
    assert not err.texts and not time.texts


def test_p2_verdicts_follow_the_slopes():
    records = [_record(g, "rivella", "forest", 0.010 - 0.0015 * g) for g in range(6)]
    records += [_record(g, "pen", "forest", 0.008 + 0.0005 * g) for g in range(6)]
    records += [_record(g, name, "kdtree", 0.005) for g in range(6) for name in ("rivella", "pen")]
    verdicts = evaluation_properties(records, {0: [], **{g: ["rivella"] for g in range(1, 6)}})
    p2 = {o["object"]: o for o in verdicts["p2"]["objects"]}
    assert p2["rivella"]["trained"] and not p2["pen"]["trained"]
    assert p2["rivella"]["slope_m_per_generation"] == pytest.approx(-0.0015)
    assert p2["rivella"]["falls"] is True and p2["pen"]["falls"] is False
    assert p2["rivella"]["beats_kdtree"] is True and p2["pen"]["beats_kdtree"] is False
    assert verdicts["p2"]["training_objects_hold"] is True
    assert verdicts["p2"]["other_objects_hold"] is False and verdicts["p2"]["holds"] is False
    assert verdicts["p3"]["introductions"] == [] and verdicts["p3"]["holds"] is None
    assert verdicts["p4"] is None
    single = evaluation_properties([_record(0, "box", "forest", 0.01)], {0: []})
    assert single["p2"]["holds"] is None and single["p2"]["objects"][0]["falls"] is None


def test_p3_without_an_introduction_says_that_objects_count_once_dreamt_of():
    """rivella_big planned at generation 3 but never experienced (all its grasps failed): P.3 has
    nothing to judge, and says why instead of 'no object was introduced'."""
    experienced = {0: [], 1: ["box"], 2: ["box"], 3: ["box"]}
    records = [_record(g, name, "forest", 0.004) for g in (0, 2) for name in ("box", "rivella_big")]
    _, p3 = p2_p3_verdicts(records, experienced)
    assert p3["holds"] is None and p3["ours"] == NO_INTRODUCTION
    assert "introduced object counts once a dream has consumed its experiences" in p3["ours"]


def test_p3_checks_earlier_objects_after_an_introduction():
    experienced = {0: [], 1: ["box"], 2: ["box"], 3: ["box", "disk"], 4: ["box", "disk"], 5: ["box", "disk"]}
    flat = [_record(g, "box", "forest", 0.004 + (0.002 if g == 0 else 0.0)) for g in range(6)]
    disk = [_record(g, "disk", "forest", 0.02 - 0.002 * g) for g in range(6)]
    verdicts = evaluation_properties(flat + disk, experienced)
    [intro] = verdicts["p3"]["introductions"]
    assert intro["generation"] == 3 and intro["objects"] == ["disk"] and intro["window"] == [2, 3, 4, 5]
    assert intro["earlier"][0]["object"] == "box" and intro["earlier"][0]["rise_m"] == pytest.approx(0.0)
    assert intro["holds"] is True and verdicts["p3"]["holds"] is True
    # the new object's 4 points fall perfectly (p = 1/24), but a 1-point window has no CI: not shown
    assert intro["new"][0]["test"]["n"] == 4 and intro["new"][0]["falls"] is False
    rising = [_record(g, "box", "forest", 0.004 + (0.001 * (g - 2) if g > 2 else 0.0)) for g in range(6)]
    verdicts = evaluation_properties(rising + disk, experienced)
    assert verdicts["p3"]["introductions"][0]["earlier"][0]["rise_m"] > 1e-3
    assert verdicts["p3"]["holds"] is False


def test_p4_compares_time_and_quality():
    records = [_record(5, "box", "forest", 0.004, quality=0.30, time_s=1.0),
               _record(5, "box", "rstar", 0.004, quality=0.29, time_s=0.3),
               _record(5, "key", "forest", 0.004, quality=0.30, time_s=1.0),
               _record(5, "key", "rstar", 0.004, quality=0.10, time_s=0.3),
               _record(5, "pen", "forest", 0.004),
               _record(5, "pen", "rstar", 0.004, fallback=True)]
    p4 = {o["object"]: o for o in evaluation_properties(records, {5: ["box"]})["p4"]["objects"]}
    assert p4["box"]["faster"] and p4["box"]["quality_equal"] and p4["box"]["holds"]
    assert p4["key"]["faster"] and p4["key"]["quality_equal"] is False and p4["key"]["holds"] is False
    assert not p4["pen"]["known"] and p4["pen"]["holds"] is None
    assert p4["box"]["tests"]["time"]["effect"] == pytest.approx(0.3)


def test_p4_summary_quotes_the_mean_time_ratio_its_test_judges():
    """A skewed R*: most plans slower than R's median, a few far faster; the mean ratio (the test's
    effect) is below 1 though the medians' ratio is above it, and the summary quotes the former."""
    plain = _record(5, "box", "forest", 0.004, quality=0.30, time_s=1.0)
    plain["values"]["time_s"] = [0.2] * 10 + [2.0] * 10                # median 1.1, mean 1.1
    star = _record(5, "box", "rstar", 0.004, quality=0.30, time_s=0.3)
    star["values"]["time_s"] = [0.05] * 8 + [1.3] * 12                 # median 1.3, mean 0.8
    for record in (plain, star):
        record["values"]["error_before_m"] = [0.004] * 20
        record["values"]["quality"] = [0.30] * 20
        times = np.array(record["values"]["time_s"])
        record["time_s"] = {"mean": float(times.mean()), "std": float(times.std()), "median": float(np.median(times)),
                            "p90": float(np.percentile(times, 90))}
    summary = p4_verdict([dict(r, schema="gmctl.evaluation/1") for r in (plain, star)])["ours"]
    assert summary.startswith("box: mean time x0.73 [")
    assert "Err equal: shown" in summary and "Q equal: shown" in summary
    assert "x1.18" not in summary                                        # 1.3 / 1.1, the medians' ratio


def test_p2_trend_verdict_is_a_test_not_a_slope_sign():
    """A zigzag with a negative least-squares slope is not a fall; a noisy steady fall is."""
    zigzag = [0.009, 0.003, 0.008, 0.002, 0.008, 0.003, 0.007]
    records = [_record(g, "box", "forest", e) for g, e in enumerate(zigzag)]
    records += [_record(g, "pen", "forest", 0.012 * 0.85 ** g * (1 + 0.1 * (-1) ** g)) for g in range(12)]
    p2 = {o["object"]: o for o in evaluation_properties(records, {0: []})["p2"]["objects"]}
    assert p2["box"]["slope_m_per_generation"] < 0 and p2["box"]["falls"] is False
    assert p2["box"]["test"]["decision"] == "not shown" and p2["box"]["test"]["p_value"] > 0.05
    assert p2["pen"]["falls"] is True and p2["pen"]["test"]["p_value"] < 0.01
    assert p2["pen"]["test"]["ci"][1] < 1.0


def test_p3_noisy_earlier_object_that_stays_put_and_one_that_rises():
    experienced = {0: [], 1: ["box"], 2: ["box"], 3: ["box", "disk"], 4: ["box", "disk"]}
    steady = [_record(g, "box", "forest", 0.004, spread=0.2, n=20, seed=1) for g in range(5)]
    verdicts = evaluation_properties(steady, experienced)
    [earlier] = verdicts["p3"]["introductions"][0]["earlier"]
    assert earlier["holds"] is True and earlier["test"]["ci"][1] <= 1e-3
    rising = [_record(g, "box", "forest", 0.004 if g < 3 else 0.006, spread=0.2, n=20, seed=1) for g in range(5)]
    [earlier] = evaluation_properties(rising, experienced)["p3"]["introductions"][0]["earlier"]
    assert earlier["holds"] is False and earlier["test"]["p_value"] < 0.05
    assert earlier["rise_m"] == pytest.approx(0.002, abs=5e-4)


def test_p4_equal_quality_needs_enough_grasps_to_show_it():
    """TOST: the same means on 3 noisy grasps cannot show equality; on 200 they do."""
    def verdict(n):
        records = [_record(5, "box", "forest", 0.004, quality=0.3, time_s=1.0, spread=0.3, n=n, seed=1),
                   _record(5, "box", "rstar", 0.004, quality=0.3, time_s=0.3, spread=0.3, n=n, seed=2)]
        return evaluation_properties(records, {5: ["box"]})["p4"]["objects"][0]
    few, many = verdict(3), verdict(200)
    assert few["quality_equal"] is False and few["holds"] is False
    assert many["quality_equal"] is True and many["error_equal"] is True and many["faster"] is True
    assert many["holds"] is True and many["decision"] == "shown"


# ------------------------------------------------------------------ the command
def test_report_evaluate_json(store_dir, cli):
    result = cli(["report", "--store", store_dir, "--evaluate", "--objects", ",".join(OBJECTS),
                  "--grasps", GRASPS, *SEARCH_CLI, "--json"])
    assert result.exit_code == 0, result.stderr
    full = result.json()
    validate(full)
    assert [r["generation"] for r in full["generations"]] == [0, 1, 2]
    for record in full["generations"]:
        validate(record)
    assert len(full["evaluation"]) == 3 * len(OBJECTS) * 2
    for record in full["evaluation"]:
        validate(record)
    p2 = {o["object"]: o for o in full["properties"]["p2"]["objects"]}
    for name in OBJECTS:
        series = sorted((r["generation"], r["error_before_m"]["mean"]) for r in full["evaluation"]
                        if r["heuristic"] == "forest" and r["object"]["name"] == name)
        slope = np.polyfit(*np.array(series).T, 1)[0]
        assert p2[name]["slope_m_per_generation"] == pytest.approx(slope)
        # three generations: the exact one-sided Mann-Kendall cannot reach p < 0.05, whatever the slope
        assert p2[name]["test"]["n"] == 3 and p2[name]["falls"] is False
        assert p2[name]["test"]["p_value"] >= 1 / 6
    assert p2["rivella"]["trained"] and p2["ball"]["trained"]
    experienced = {e["generation"]: e["objects"] for e in full["properties"]["p3"]["experienced"]}
    assert experienced == {0: [], 1: ["box", "rivella"], 2: ["ball", "box", "rivella"]}
    [intro] = full["properties"]["p3"]["introductions"]
    assert intro["generation"] == 2 and intro["objects"] == ["ball"]
    assert {e["object"] for e in intro["earlier"]} == {"rivella", "box"}
    assert full["properties"]["p4"] is None
    # the table form reads the same cache: the tables on stdout, the notes on stderr
    table = cli(["report", "--store", store_dir, "--evaluate", "--objects", ",".join(OBJECTS), "--grasps", GRASPS, *SEARCH_CLI])
    assert table.exit_code == 0
    text = " ".join(table.stdout.split())
    assert "epsilon before post-optimisation" in text and "P.3 ball introduced at generation 2" in text
    assert f"{3 * len(OBJECTS) * 2} from the cache, 0 planned" in table.stderr


def test_report_rstar_table_and_plots(store_dir, cli, tmp_path):
    result = cli(["report", "--store", store_dir, "--rstar", "--objects", "rivella,rivella_big", "--grasps", GRASPS, *SEARCH_CLI,
                  "--generations", "1,2", "--plot", tmp_path / "plots"])
    assert result.exit_code == 0, result.stderr
    text = " ".join(result.stdout.split())  # rich wraps long lines
    assert "R vs R* at generation 2" in text and "R* does not cover rivella_big, so R planned" in text
    assert {"epsilon_per_object.png", "rstar_vs_r.png"} <= {p.name for p in (tmp_path / "plots").iterdir()}
    full = cli(["report", "--store", store_dir, "--rstar", "--objects", "rivella,rivella_big", "--grasps", GRASPS, *SEARCH_CLI,
                "--generations", "1,2", "--json"]).json()
    validate(full)
    p4 = {o["object"]: o for o in full["properties"]["p4"]["objects"]}
    assert p4["rivella"]["known"] and not p4["rivella_big"]["known"] and p4["rivella_big"]["holds"] is None
    assert full["settings"]["rstar_generation"] == 2
    from gmctl.report.plots import evaluation_figures

    figures = evaluation_figures(full["evaluation"], full["properties"]["p3"])
    assert set(figures) == {"epsilon_per_object.png", "rstar_vs_r.png"}
    assert_integer_generation_ticks(figures["epsilon_per_object.png"].axes[0])


def test_report_rstar_without_a_model_exits_6(bare_store, cli):
    result = cli(["report", "--store", bare_store, "--rstar", "--objects", "box", "--grasps", 1])
    assert_clean_error(result, EXIT_INSUFFICIENT, "no R*", "gmctl train")
    assert not (bare_store / "cache").exists() or not list((bare_store / "cache").glob("evaluation-*"))


def test_report_refuses_bad_evaluation_options(bare_store, cli):
    assert_clean_error(cli(["report", "--store", bare_store, "--grasps", 3]), EXIT_USAGE, "--grasps", "--evaluate")
    assert_clean_error(cli(["report", "--store", bare_store, "--evaluate", "--objects", "teapot"]), EXIT_INPUT,
                       "teapot")
    assert_clean_error(cli(["report", "--store", bare_store, "--evaluate", "--generations", "3"]), EXIT_INPUT,
                       "no generation 3")
    assert_clean_error(cli(["report", "--store", bare_store, "--evaluate", "--grasps", 0]), EXIT_USAGE, "grasps")


def test_report_evaluate_on_an_empty_store(tmp_path, cli):
    result = cli(["report", "--store", tmp_path / "empty", "--evaluate", "--json"])
    assert result.exit_code == 0
    full = result.json()
    validate(full)
    assert full["evaluation"] == [] and full["generations"] == []
