"""The benchmark runner's tools: module selection, figure parsing, the mixed baseline folder."""

from __future__ import annotations

from bench.__main__ import selected
from bench.compare import _mixed_folder, parse_figures
from bench.util import figure


def test_a_full_module_name_selects_that_module_alone():
    modules = ["bench_plan", "bench_plan_many", "bench_quality"]
    assert selected(modules, []) == modules
    assert selected(modules, ["bench_plan"]) == ["bench_plan"]
    assert selected(modules, ["plan"]) == ["bench_plan", "bench_plan_many"]
    assert selected(modules, ["bench_plan", "qual"]) == ["bench_plan", "bench_quality"]
    assert selected(modules, ["nothing"]) == []


def test_figures_round_trip_through_the_parser(capsys):
    print("== bench_x")
    figure("rivella forest: time per grasp, median", 0.01937, "s", "< 0.05 s")
    figure("box: p90 / median", 3.21, "")
    figure("share", float("nan"), "%")
    parsed = parse_figures(capsys.readouterr().out)
    assert [(m, n, u) for m, n, _, u in parsed] == [
        ("bench_x", "rivella forest: time per grasp, median", "s"), ("bench_x", "box: p90 / median", ""),
        ("bench_x", "share", "%")]
    assert parsed[0][2] == 0.01937 and parsed[1][2] == 3.21


def test_the_mixed_folder_takes_bench_from_here_and_the_rest_from_the_baseline(tmp_path):
    baseline, here, mixed = tmp_path / "base", tmp_path / "here", tmp_path / "mixed"
    for folder in (baseline / "gmctl", baseline / "bench", baseline / ".git", here / "bench", mixed):
        folder.mkdir(parents=True)
    (baseline / "README.md").write_text("old\n")
    _mixed_folder(baseline, here, mixed)
    assert sorted(p.name for p in mixed.iterdir()) == ["README.md", "bench", "gmctl"]
    assert (mixed / "bench").resolve() == (here / "bench").resolve()
    assert (mixed / "gmctl").resolve() == (baseline / "gmctl").resolve()
    assert (mixed / "README.md").read_text() == "old\n"
