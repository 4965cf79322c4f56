"""The benchmark runner's tools: module selection, figure parsing, the mixed baseline folder."""

from __future__ import annotations

import pytest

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


def test_the_suite_benchmark_reads_pytest_summary_line():
    from bench.bench_suite import outcome_counts

    output = "....\n===== 3 failed, 1107 passed, 2 skipped, 1 error in 99.95s (0:01:39) =====\n"
    assert outcome_counts(output) == {"passed": 1107, "failed": 3, "skipped": 2, "error": 1}
    assert outcome_counts("1110 passed in 94.60s (0:01:34)\n") == {"passed": 1110, "failed": 0, "error": 0,
                                                                   "skipped": 0}
    # the last summary counts (a test's own output may hold such words earlier)
    assert outcome_counts("2 passed in 1s\n... 5 passed, 2 errors in 3.0s\n")["error"] == 2
    with pytest.raises(ValueError, match="no pytest summary"):
        outcome_counts("collecting ... Interrupted: 1 error during collection\n")
