"""Draw evolve runs as Fig. 6 does: |S_n| per 10^5 samples per generation, and its shape.

Each ``*.ndjson`` is the stdout of one real ``gmctl evolve`` run (one gmctl.evolve/1 record per
generation); the file name says N_i, beta and rho. The stable generation (the stated criterion,
``gmctl.manifold.stability.first_stable``) is marked on each curve that has one. Run from the
repository root:

    .venv/bin/python docs/paper/calibration/plot_calibration.py            # every run here
    .venv/bin/python docs/paper/calibration/plot_calibration.py --out fig6-rho0.1 RUN.ndjson ...
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from gmctl.manifold.stability import StabilityCriterion, first_stable

HERE = Path(__file__).resolve().parent


def load(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Generations, |S_n| and |S_n| scaled to N_i = 10^5 of one run."""
    rows = [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
    rows = [r for r in rows if r.get("schema") == "gmctl.evolve/1"]
    generation = np.array([r["generation"] for r in rows])
    new = np.array([r["new_samples"] for r in rows], dtype=float)
    per_1e5 = np.array([r["new_samples"] * 100_000 / r["samples"] for r in rows])
    return generation, new, per_1e5


def main() -> None:
    """Write OUT.png and OUT.csv beside the runs."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="*", type=Path)
    parser.add_argument("--out", default="calibration")
    args = parser.parse_args()
    runs = args.runs or sorted(HERE.glob("*.ndjson"))
    criterion = StabilityCriterion()
    fig = Figure(figsize=(11, 5.2))
    left, right = fig.subplots(1, 2)
    lines = ["run,generation,new_samples_per_1e5,stable_from"]
    for path in runs:
        generation, new, per_1e5 = load(path)
        if generation.size == 0:
            continue
        stable = first_stable(new, criterion)
        style = ":" if path.name.startswith("old-") else "--" if "warm-only" in path.name else "-"
        label = path.stem.replace("cal-", "") + (f" (stable from {generation[stable - 1]})" if stable else "")
        (line,) = left.plot(generation, per_1e5, style, marker=".", ms=3, label=label)
        right.plot(generation, per_1e5 / per_1e5[: min(5, per_1e5.size)].mean(), style, marker=".", ms=3,
                   color=line.get_color())
        if stable:
            right.axvline(generation[stable - 1], color=line.get_color(), lw=0.8, alpha=0.7)
        lines += [f"{path.stem},{g},{v:.1f},{generation[stable - 1] if stable else ''}"
                  for g, v in zip(generation, per_1e5, strict=True)]
    left.set(xlabel="generation", ylabel="|S_n| per 10^5 samples", yscale="log",
             title="new samples per generation (real evolve runs)")
    right.axhline(criterion.fraction, color="grey", lw=0.8)
    right.set(xlabel="generation", ylabel="|S_n| / mean of generations 1-5",
              title="shape; stable (5-generation mean <= 0.5, grey) from the marked generation")
    right.title.set_fontsize(9)
    handles, labels = left.get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=3, fontsize=7, frameon=False)
    for ax in (left, right):
        ax.xaxis.get_major_locator().set_params(integer=True)
    fig.tight_layout(rect=(0, 0.13, 1, 1))
    fig.savefig(HERE / f"{args.out}.png", dpi=110)
    (HERE / f"{args.out}.csv").write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
