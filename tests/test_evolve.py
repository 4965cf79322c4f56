"""gmctl evolve: the protocol loop, its resumption, introductions, evaluations (tiny stores)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from helpers import assert_clean_error

from gmctl.errors import EXIT_INPUT, EXIT_USAGE, InputError
from gmctl.manifold.stability import first_stable
from gmctl.schemas import validate
from gmctl.store import Store
from gmctl.workflow.evolve import (
    Evolution,
    EvolveSettings,
    Introduction,
    StabilityCriterion,
    grasps_for,
    is_stable,
    planning_seed,
    settings_for_preset,
    training_schedule,
)

#: A tiny evolution: small N_i and forest, few grasps, short searches.
TINY = dict(n_samples=1500, grasps=3, iterations=5, attempts=2, forest_settings={"n_trees": 3, "max_depth": 6},
            evaluate_grasps=1, evaluate_objects=("box",))
#: BIC over at most 4 components in the tiny dreams (the default 8 takes twice as long).
TINY_M_MAX = 4
TINY_CLI = ["--samples", "1500", "--grasps", "3", "--iterations", "5", "--attempts", "2", "--trees", "3",
            "--depth", "6", "--m-max", str(TINY_M_MAX), "--evaluate-grasps", "1", "--evaluate-objects", "box"]


def tiny(preset: str = "balanced", **changes: object) -> EvolveSettings:
    """The preset's settings with ``TINY`` and ``changes``, dreaming with ``TINY_M_MAX``."""
    settings = settings_for_preset(preset, **{**TINY, **changes})
    return replace(settings, params=settings.params.with_(m_max=TINY_M_MAX))


class Killed(Exception):
    """Stands for a kill at a chosen point of the loop."""


def _kill_at(event, generation):
    def hook(name, g):
        if (name, g) == (event, generation):
            raise Killed(f"{name} at {g}")
    return hook


def _batch_generations(store):
    """For every experience batch, the generations its rows were planned at."""
    experiences = store.load_experiences()
    return {b: sorted(set(np.asarray(experiences.generation)[np.asarray(experiences.batch) == b].tolist()))
            for b in store.experience_batches()}


# ------------------------------------------------------------------ stability and the schedule
def test_stability_criterion_on_known_series():
    criterion = StabilityCriterion(window=2, fraction=0.5)
    assert not is_stable([10.0, 10.0, 1.0], criterion)  # a phase needs two windows' generations
    assert is_stable([10.0, 10.0, 4.0, 4.0], criterion)  # newest window 4 <= 0.5 x 10
    assert not is_stable([10.0, 10.0, 6.0, 6.0], criterion)  # 6 > 5
    assert not is_stable([10.0, 10.0, 1.0, 10.0], criterion)  # 5.5: one novel generation is not stable
    # in hindsight: stable from the window after the last one above the threshold
    assert first_stable([10, 10, 4, 4, 9, 9, 2, 2], criterion) == 7
    assert first_stable([10, 10, 9, 9, 9], criterion) is None
    assert first_stable([0, 0, 0], criterion) == 1


def test_schedule_introduces_objects_when_stable_one_at_a_time():
    settings = settings_for_preset("balanced", generations=30, introductions=(Introduction("rivella_big"),
                                                                              Introduction("disk")),
                                   stability=StabilityCriterion(window=2, fraction=0.5))
    # |S_n|: falls, stable at 4 (window 3..4 = 1 <= 0.5 x 5.5); big is introduced, planned at 4, so
    # generation 5 opens the next phase (8, novel again), stable at 8 (1 <= 0.5 x 4.5); then disk
    series = {1: 10, 2: 1, 3: 1, 4: 1, 5: 8, 6: 1, 7: 1, 8: 1, 9: 9}
    schedule = training_schedule(series, 9, settings)
    assert schedule.introduced == {4: ["rivella_big"], 8: ["disk"]}
    assert schedule.training[3] == ["rivella", "box"] and schedule.training[4][-1] == "rivella_big"
    assert schedule.training[9] == ["rivella", "box", "rivella_big", "disk"] and schedule.pending == []
    assert schedule.stable[4] and not schedule.stable[5] and not schedule.stable[7] and schedule.stable[8]


def test_schedule_introduces_at_the_latest_generation_when_never_stable():
    settings = settings_for_preset("balanced", generations=30, introductions=(Introduction("disk", None, 6),))
    schedule = training_schedule({g: 5.0 for g in range(1, 9)}, 8, settings)  # never stable
    assert schedule.introduced == {6: ["disk"]} and not any(schedule.stable.values())


def test_schedule_with_a_fixed_generation():
    settings = settings_for_preset("balanced", generations=9, introductions=(Introduction.parse("ball@3"),))
    schedule = training_schedule({g: 5.0 for g in range(1, 6)}, 5, settings)
    assert schedule.introduced == {3: ["ball"]} and "ball" not in schedule.training[2]


def test_introduction_text():
    assert Introduction.parse("disk@stable") == Introduction("disk", None)
    assert Introduction.parse("disk") == Introduction("disk", None)
    assert Introduction.parse("disk@40") == Introduction("disk", 40)
    assert Introduction.parse("disk@stable:60") == Introduction("disk", None, 60)
    for bad in ("disk@soon", "@3", "disk@-1", "disk@stable:x", "disk@4:6"):
        with pytest.raises(InputError):
            Introduction.parse(bad)


def test_seeds_differ_per_generation_and_object_and_random_grasps_stay_in_range():
    seeds = {planning_seed(0, g, name) for g in range(50) for name in ("rivella", "box")}
    assert len(seeds) == 100
    assert planning_seed(0, 3, "box") == planning_seed(0, 3, "box") != planning_seed(1, 3, "box")
    random = settings_for_preset("balanced-random", generations=1)
    counts = [grasps_for(random, g, "box") for g in range(200)]
    assert min(counts) >= 10 and max(counts) <= 30 and len(set(counts)) > 10
    assert {grasps_for(settings_for_preset("balanced", generations=1), g, "box") for g in range(5)} == {20}


# ------------------------------------------------------------------ the loop on a store
@pytest.fixture(scope="module")
def evolved(tmp_path_factory):
    """Three generations, killed once after recording generation 1's batch and resumed."""
    root = tmp_path_factory.mktemp("evolve") / "s"
    store = Store(root)
    settings = tiny(generations=3, evaluate_every=2, introductions=(Introduction("ball", 2),))
    with pytest.raises(Killed):
        Evolution(store, settings, on_event=_kill_at("recorded", 1)).run()
    interrupted = {"generations": [i.index for i in store.generations()], "batches": _batch_generations(store)}
    records = []
    Evolution(store, settings).run(emit=records.append)
    return store, settings, interrupted, records


def test_resume_does_not_record_a_batch_twice(evolved):
    store, settings, interrupted, records = evolved
    # the kill came after generation 1's batch was written and before its dream
    assert interrupted["generations"] == [0, 1]
    assert sorted(g for gs in interrupted["batches"].values() for g in gs) == [0, 1]
    batches = _batch_generations(store)
    assert sorted(g for gs in batches.values() for g in gs) == [0, 1, 2]  # one batch per generation
    assert all(len(gs) == 1 for gs in batches.values())
    assert [r["generation"] for r in records] == [2, 3]
    assert records[0]["resumed"] and not records[1]["resumed"]
    for record in records:
        validate(record)
    # each dream consumed exactly the batch planned on its parent
    for info in store.generations()[1:]:
        assert len(info.consumed) == 1 and batches[info.consumed[0]] == [info.index - 1]
    assert store.verify().sound


def test_introduction_joins_the_training_set(evolved):
    store, _, _, records = evolved
    experiences = store.load_experiences()
    by_generation = {g: set(np.asarray(experiences.object)[np.asarray(experiences.generation) == g].tolist())
                     for g in (0, 1, 2)}
    assert "ball" not in by_generation[0] | by_generation[1]
    assert "ball" in by_generation[2]
    assert records[1]["introduced"] == ["ball"] and records[1]["objects"][-1] == "ball"
    # the seeds recorded with the experiences are the planning seeds of (seed, generation, object)
    ball = np.asarray(experiences.object) == "ball"
    assert set(np.asarray(experiences.seed)[ball].tolist()) == {planning_seed(0, 2, "ball")}


def test_evaluations_are_written_once(evolved):
    store, settings, _, _ = evolved
    found = store.evaluations("epsilon")
    # every 2nd generation and the last: 0, 2 and 3
    assert [e.generation for e in found] == [0, 2, 3]
    for evaluation in found:
        assert {r["object"]["name"] for r in evaluation.records} == {"box", "rivella", "ball"}
        for record in evaluation.records:
            validate(record)
            assert record["generation"] == evaluation.generation and record["grasps"] == 1
            assert record["error_before_m"]["mean"] > 0
    stamps = [e.path.stat().st_mtime_ns for e in found]
    assert Evolution(store, settings).run() == []  # finished: nothing planned, nothing rewritten
    assert [e.path.stat().st_mtime_ns for e in store.evaluations("epsilon")] == stamps


def test_a_kill_before_recording_replans_the_same_grasps(tmp_path):
    settings = tiny(generations=1)
    killed = Store(tmp_path / "k")
    with pytest.raises(Killed):
        Evolution(killed, settings, on_event=_kill_at("planned", 0)).run()
    assert killed.experience_batches() == [] and [i.index for i in killed.generations()] == [0]
    Evolution(killed, settings).run()
    straight = Store(tmp_path / "s")
    with pytest.raises(Killed):   # its batch is what is compared: its dream is not needed
        Evolution(straight, settings, on_event=_kill_at("recorded", 0)).run()
    assert len(straight.experience_batches()) == 1
    a, b = killed.load_experiences(), straight.load_experiences()
    assert np.array_equal(a.joints, b.joints) and np.array_equal(a.seed, b.seed)


# ------------------------------------------------------------------ the command
def test_cli_runs_and_resumes(cli, tmp_path):
    store = tmp_path / "c"
    first = cli(["evolve", "--store", store, "--generations", "1", *TINY_CLI])
    assert first.exit_code == 0, first.stderr
    [record] = first.ndjson()
    validate(record)
    assert record["generation"] == 1 and "gmctl evolve: generation 1" in first.stderr
    made = Store(store).generations()[1]
    assert made.params["m_max"] == TINY_M_MAX and len(made.stats["bic"]) == TINY_M_MAX  # --m-max reached the dream
    again = cli(["evolve", "--store", store, "--generations", "1", *TINY_CLI])
    assert again.exit_code == 0 and again.ndjson() == []
    assert len(Store(store).experience_batches()) == 1


def test_cli_bad_input(cli, tmp_path):
    assert_clean_error(cli(["evolve", "--store", tmp_path / "x"]), EXIT_USAGE, "--generations")
    assert_clean_error(cli(["evolve", "--store", tmp_path / "x", "--generations", "1", "--introduce", "disk@soon"]),
                       EXIT_INPUT, "disk@soon", "stable")
    assert_clean_error(cli(["evolve", "--store", tmp_path / "x", "--generations", "1", "--objects", "teapot"]),
                       EXIT_INPUT, "teapot")
    for low_high in ("4-2", "0-3"):  # were exit 3 naming the setting grasps_range
        assert_clean_error(cli(["evolve", "--store", tmp_path / "x", "--generations", "1", "--grasps-range", low_high]),
                           EXIT_USAGE, "--grasps-range", "1 <= LOW <= HIGH", low_high)
    assert_clean_error(cli(["evolve", "--store", tmp_path / "x", "--generations", "1", "--introduce", "box@3"]),
                       EXIT_INPUT, "box:", "--objects", "--introduce")  # box is trained from the start
    assert not (tmp_path / "x").exists()


def test_evolve_on_a_table_plans_and_executes_with_the_support(tmp_path, monkeypatch):
    import gmctl.workflow.evolve as evolve_module
    from gmctl.sim.support import SupportSettings

    seen = {"plan": [], "execute": []}
    plan, execute = evolve_module.plan_grasps, evolve_module.execute_grasp

    def plan_spy(*args, **kwargs):
        seen["plan"].append(kwargs.get("support"))
        return plan(*args, **kwargs)

    def execute_spy(*args, **kwargs):
        seen["execute"].append(kwargs.get("support"))
        return execute(*args, **kwargs)

    monkeypatch.setattr(evolve_module, "plan_grasps", plan_spy)
    monkeypatch.setattr(evolve_module, "execute_grasp", execute_spy)
    settings = tiny(generations=1, support=SupportSettings(pose_index=0), objects=("box",), grasps=4, iterations=40,
                    attempts=5)
    records = []
    Evolution(Store(tmp_path / "t"), settings).run(emit=records.append)
    assert seen["plan"] and all(s is not None and s.pose_index == 0 for s in seen["plan"])
    assert len(seen["execute"]) == 4 and all(s is seen["plan"][0] for s in seen["execute"])
    assert [r["generation"] for r in records] == [1] and records[0]["grasps"]["box"]["succeeded"] >= 1
