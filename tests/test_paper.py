"""make paper-quick end to end: the protocol's stores, R* and the paper's figures and verdicts."""

from __future__ import annotations

import csv
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from helpers import assert_clean_error
from PIL import Image

from gmctl.errors import EXIT_INPUT
from gmctl.schemas import validate
from gmctl.store import Store

ROOT = Path(__file__).resolve().parent.parent
FIGURES = ("fig4_manifold", "fig6_new_samples", "fig7_epsilon", "fig8_epsilon", "fig9_rstar", "p5_physics")


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    """The stores and figures of ``make paper-quick`` (run through make, as a user would); its report
    also prints its ``gmctl.paper/1`` record (``QUICK_REPORT=--json``), the only output on stdout
    (``make -s``)."""
    folder = tmp_path_factory.mktemp("paper")
    stores, out = folder / "stores", folder / "out"
    env = {**os.environ, "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}"}
    result = subprocess.run(["make", "-s", "--no-print-directory", "-C", str(ROOT), "paper-quick",
                             f"PAPER_QUICK_STORE={stores}", f"PAPER_QUICK_OUT={out}", f"BIN={Path(sys.executable).parent}",
                             "QUICK_REPORT=--json"],
                            capture_output=True, text=True, env=env)
    assert result.returncode == 0, result.stderr[-3000:]
    return stores, out, result


def test_quick_writes_every_figure_with_its_data(quick):
    _, out, _ = quick
    for stem in FIGURES:
        for ext in ("png", "svg", "csv"):
            assert (out / f"{stem}.{ext}").stat().st_size > 0, (stem, ext)
        image = np.asarray(Image.open(out / f"{stem}.png").convert("L"), dtype=float)
        assert image.shape[0] > 150 and image.shape[1] > 300 and image.std() > 10  # drawn, not blank
        assert "<svg" in (out / f"{stem}.svg").read_text()[:500]


def test_quick_figures_keep_their_legends_on_the_canvas(quick, tmp_path, monkeypatch):
    """No tight crop: a figure's files are its whole canvas (PNG at 120 dpi, SVG in points: the
    same inches), and the legends outside the panels (Fig. 4 right, Fig. 6 below) lie inside it,
    because the constrained layout made room for them."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    from gmctl.report import paper

    stores, out, _ = quick
    for stem in FIGURES:
        width, height = Image.open(out / f"{stem}.png").size
        svg = re.search(r'width="([\d.]+)pt" height="([\d.]+)pt"', (out / f"{stem}.svg").read_text()[:1000])
        assert (width / 120, height / 120) == pytest.approx((float(svg[1]) / 72, float(svg[2]) / 72), abs=0.01)
    figures = []
    save = paper._save
    monkeypatch.setattr(paper, "_save", lambda fig, *args: figures.append(fig) or save(fig, *args))
    data = paper.gather(paper.find_stores(stores))
    paper.figure4(data, tmp_path)
    paper.figure6(data, tmp_path)
    for fig in figures:
        canvas = FigureCanvasAgg(fig)
        canvas.draw()  # the layout the files were saved with (frozen after the PNG)
        legends = fig.legends + [ax.get_legend() for ax in fig.axes if ax.get_legend() is not None]
        assert legends
        for legend in legends:
            box = legend.get_window_extent(canvas.get_renderer())
            assert box.x0 >= 0 and box.y0 >= 0 and box.x1 <= fig.bbox.x1 and box.y1 <= fig.bbox.y1, box


def test_quick_csvs_carry_the_plotted_numbers(quick):
    stores, out, _ = quick
    with open(out / "fig6_new_samples.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert {r["store"] for r in rows} == {"balanced", "balanced-random", "aggressive", "conservative"}
    balanced = Store(stores / "balanced")
    stats = {i.index: i.stats["new_samples"] for i in balanced.generations()}
    for row in (r for r in rows if r["store"] == "balanced"):
        assert int(row["new_samples"]) == stats[int(row["generation"])]
        # scaled to N_i = 10^5 from the store's 2000
        assert float(row["new_samples_per_1e5"]) == pytest.approx(int(row["new_samples"]) * 100_000 / 2000, abs=0.1)
    with open(out / "fig7_epsilon.csv") as fh:
        epsilon = list(csv.DictReader(fh))
    objects = {r["object"] for r in epsilon}
    assert {"rivella", "box", "ball", "rivella_big", "disk"} <= objects  # the quick run's objects
    assert {int(r["generation"]) for r in epsilon} == {0, 2, 4}  # every 2nd generation, the last
    assert all(float(r["mean_mm"]) > 0 for r in epsilon)
    with open(out / "fig9_rstar.csv") as fh:
        table = list(csv.DictReader(fh))
    assert {r["heuristic"] for r in table} >= {"R"} and len(table) == 6  # three objects, R and R*


def test_quick_paper_md_has_a_verdict_per_property(quick):
    _, out, result = quick
    text = (out / "paper.md").read_text()
    for number in range(1, 6):
        match = re.search(rf"^## P\.{number} .*: (holds|does not hold|not enough data)$", text, re.MULTILINE)
        assert match, f"P.{number}"
    assert "- paper: 27 of 30 real pick-and-place trials succeeded" in text and "plans per trial" in text
    assert "| object | heuristic | Err (cm) | Q | Time (s) | valid |" in text
    # P.4 and P.5 have data: R* was trained and its grasps tried in physics
    assert not re.search(r"^## P\.[45] .*not enough data$", text, re.MULTILINE)
    assert "P.5: " in result.stderr


def test_quick_stores_are_sound_and_hold_the_protocol(quick):
    stores, _, result = quick
    main = Store(stores / "balanced")
    assert main.verify().sound
    assert [i.index for i in main.generations()] == list(range(5))
    experiences = main.load_experiences()
    by_generation = {g: set(np.asarray(experiences.object)[np.asarray(experiences.generation) == g].tolist())
                     for g in range(4)}
    # stability needs two 5-generation windows, so they join at the latest generations given: 2 and 3
    # (experiences are the successes: a generation may have none on a new object)
    assert by_generation[0] | by_generation[1] == {"rivella", "box"}
    # the objects planned on, per generation made (one log line each); the successes may miss one
    planned = dict(re.findall(r"^gmctl evolve: generation (\d+): ([a-z_, ]+);", result.stderr, re.MULTILINE)[:4])
    assert planned == {"1": "rivella, box", "2": "rivella, box", "3": "rivella, box, rivella_big",
                       "4": "rivella, box, rivella_big, disk"}
    assert "disk" not in set().union(*(by_generation[g] for g in (0, 1, 2)))
    [rstar] = main.evaluations("rstar")
    for record in rstar.records:
        validate(record)
    trials = [r for r in rstar.records if r["schema"] == "gmctl.rstar_physics/1"]
    assert [t["object"]["name"] for t in trials] == ["rivella", "box"]
    assert all(0 <= t["successes"] <= t["grasps"] == 1 for t in trials)
    for preset in ("balanced-random", "aggressive", "conservative"):
        store = Store(stores / preset)
        assert [i.index for i in store.generations()] == list(range(3))
        assert store.generations()[1].params["beta"] > 0
    betas = {p: Store(stores / p).generations()[1].params["beta"] for p in ("aggressive", "conservative")}
    assert betas["aggressive"] > betas["conservative"]


def test_paper_record_and_bad_stores(quick, cli, tmp_path):
    stores, out, result = quick
    record = json.loads(result.stdout)   # the report's record, printed by make paper-quick
    validate(record)
    assert record["schema"] == "gmctl.paper/1"
    assert {Path(name).name for name in record["files"]} == {p.name for p in out.iterdir()}
    assert set(record["stores"]) == {"balanced", "balanced-random", "aggressive", "conservative"}
    assert all(v["holds"] in (True, False, None) for v in record["verdicts"].values())
    empty = tmp_path / "empty"
    empty.mkdir()
    bad = cli(["report", "--paper", tmp_path / "none", "--stores", empty])
    assert_clean_error(bad, EXIT_INPUT, "holds no store", "gmctl evolve")
    assert not (tmp_path / "none").exists()
