"""Draw the calibration runs of docs/manifold-defaults.md: |S_n| per 10^5 samples per generation.

Each ``*.ndjson`` here is the stdout of one real ``gmctl evolve`` run (one gmctl.evolve/1 record
per generation); the file name says N_i, beta and rho. Run from the repository root:

    .venv/bin/python docs/paper/calibration/plot_calibration.py
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

HERE = Path(__file__).resolve().parent


def load(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """Generations and |S_n| scaled to N_i = 10^5 of one run."""
    rows = [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
    rows = [r for r in rows if r.get("schema") == "gmctl.evolve/1"]
    generation = np.array([r["generation"] for r in rows])
    per_1e5 = np.array([r["new_samples"] * 100_000 / r["samples"] for r in rows])
    return generation, per_1e5


def main() -> None:
    """Write calibration.png (and .csv) beside the runs."""
    fig = Figure(figsize=(11, 5.2))
    left, right = fig.subplots(1, 2)
    lines = ["run,generation,new_samples_per_1e5"]
    for path in sorted(HERE.glob("*.ndjson")):
        generation, per_1e5 = load(path)
        if generation.size == 0:
            continue
        style = ":" if path.name.startswith("old-") else "--" if "warm-only" in path.name else "-"
        label = path.stem.replace("cal-", "")
        left.plot(generation, per_1e5, style, marker=".", label=label)
        right.plot(generation, per_1e5 / per_1e5[: min(5, per_1e5.size)].mean(), style, marker=".", label=label)
        lines += [f"{path.stem},{g},{v:.1f}" for g, v in zip(generation, per_1e5, strict=True)]
    left.set(xlabel="generation", ylabel="|S_n| per 10^5 samples", yscale="log",
             title="new samples per generation (real evolve runs)")
    right.axhline(0.5, color="grey", lw=0.8)
    right.set(xlabel="generation", ylabel="|S_n| / mean of generations 1-5",
              title="shape; stable below 0.5 (grey)")
    handles, labels = left.get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=3, fontsize=7, frameon=False)
    for ax in (left, right):
        ax.xaxis.get_major_locator().set_params(integer=True)
    fig.tight_layout(rect=(0, 0.13, 1, 1))
    fig.savefig(HERE / "calibration.png", dpi=110)
    (HERE / "calibration.csv").write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
