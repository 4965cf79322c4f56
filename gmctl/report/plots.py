"""Plots of the report (matplotlib, Agg backend, PNG files).

- ``new_samples.png``: |S_n| per generation (P.1, paper Fig. 6).
- ``holdout_error.png``: R's and the kd-tree's held-out positioning error (P.2, Fig. 7).
- ``manifold_pca.png``: manifold samples of a few generations projected on the first two
  principal components of the newest generation (Fig. 4), experiences marked.
- ``epsilon_per_object.png`` (``gmctl report --evaluate``): R's planned epsilon per object and
  generation, one line per object, the kd-tree baseline in grey, new objects' introductions
  marked (Fig. 7, 8).
- ``rstar_vs_r.png`` (``--rstar``): bars of Err, Q and time of R and R* per object (Fig. 9).

:func:`report_figures` and :func:`evaluation_figures` build the figures (tests read their axes);
:func:`plot_report` and :func:`plot_evaluation` write them. Generation axes have whole-numbered
ticks (:func:`gmctl.report.axes.integer_generations`), the manifold panels share their axes.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from matplotlib.figure import Figure

from gmctl.report.axes import integer_generations
from gmctl.report.figure_files import save_figure
from gmctl.report.projection import project_generations, spread

if TYPE_CHECKING:  # annotations only
    from gmctl.store import Store


def _subplots(*grid, figsize: tuple, **options) -> tuple:
    """A figure and its axes; matplotlib's object interface: files only, no pyplot state, no window.

    The constrained layout fits titles, suptitles and legends to the canvas, so the files need
    no ``bbox_inches="tight"`` (a second layout pass) and keep the size asked for.
    """
    fig = Figure(figsize=figsize, layout="constrained")
    return fig, fig.subplots(*grid, **options)


def _save_all(figures: dict[str, Figure], folder: Path | str) -> list[Path]:
    """Each figure as ``folder/name``, atomically; the paths in the order given."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    written = []
    for name, fig in figures.items():
        written.append(save_figure(fig, folder / name, dpi=110))
    return written


def report_figures(store: Store, rows: list[dict], max_panels: int = 6) -> dict[str, Figure]:
    """The report's figures by file name: new samples (P.1), held-out error (P.2), manifold PCA.

    Parameters
    ----------
    store : Store
        The store the rows describe (the manifold panels load its generations).
    rows : list of dict
        ``gmctl.report/1`` generation rows, oldest first.
    max_panels : int
        Generations shown in the manifold figure, spread evenly from the first to the last.
    """
    figures = {}
    generations = [r["generation"] for r in rows]

    fig, ax = _subplots(figsize=(6, 3.5))
    ax.plot(generations, [r["new_samples"] for r in rows], "o-")
    ax.set_xlabel("generation")
    ax.set_ylabel("|S_n| (new samples)")
    ax.set_title("P.1: new samples per generation")
    ax.grid(alpha=0.3)
    integer_generations(ax)
    figures["new_samples.png"] = fig

    fig, ax = _subplots(figsize=(6, 3.5))
    to_mm = lambda key: [np.nan if r[key] is None else 1000 * r[key] for r in rows]  # noqa: E731
    ax.plot(generations, to_mm("holdout_error_m"), "o-", label="forest R")
    ax.plot(generations, to_mm("kdtree_holdout_error_m"), "s--", color="grey", label="kd-tree [14]")
    ax.set_xlabel("generation")
    ax.set_ylabel("positioning error (mm)")
    ax.set_title("P.2: held-out error of the heuristic")
    ax.legend()
    ax.grid(alpha=0.3)
    integer_generations(ax)
    figures["holdout_error.png"] = fig

    if rows:
        picks = [rows[i]["generation"] for i in spread(len(rows), max_panels)]
        projection = project_generations(store, picks, max_points=5000)
        # shared axes: every panel is on the same projection, so positions compare across panels
        fig, axes = _subplots(1, len(picks), figsize=(3 * len(picks), 3.2), squeeze=False, sharex=True, sharey=True)
        for ax, panel in zip(axes[0], projection.panels, strict=True):
            ax.scatter(panel.samples[:, 0], panel.samples[:, 1], s=1, alpha=0.3)
            if panel.experiences.shape[0]:
                e = panel.experiences
                ax.scatter(e[:, 0], e[:, 1], s=12, color="tab:red", edgecolor="k", linewidth=0.3)
            ax.set_title(f"generation {panel.generation.index}")
            ax.set_xlabel(projection.axis_label(0))
        axes[0][0].set_ylabel(projection.axis_label(1))
        fig.suptitle(f"manifold on the PCA of generation {picks[-1]}; experiences in red")
        figures["manifold_pca.png"] = fig
    return figures


def plot_report(store: Store, rows: list[dict], folder: Path | str, max_panels: int = 6) -> list[Path]:
    """Write the report's PNG files (:func:`report_figures`) into ``folder``; return their paths."""
    return _save_all(report_figures(store, rows, max_panels), folder)


def evaluation_figures(records: list[dict], p3: dict) -> dict[str, Figure]:
    """The evaluation's figures by file name: epsilon per object, and R against R* when evaluated.

    Parameters
    ----------
    records : list of dict
        ``gmctl.evaluation/1`` records.
    p3 : dict
        The ``p3`` verdict of :func:`gmctl.report.evaluate.evaluation_properties` (its
        ``introductions`` are drawn as vertical lines).
    """
    figures = {}
    names = list(dict.fromkeys(r["object"]["name"] for r in records))

    def series(kind: str, name: str) -> tuple[np.ndarray, np.ndarray]:
        rows = sorted((r for r in records if r["heuristic"] == kind and r["object"]["name"] == name),
                      key=lambda r: r["generation"])
        mean = [np.nan if r["error_before_m"]["mean"] is None else 1000 * r["error_before_m"]["mean"] for r in rows]
        return np.array([r["generation"] for r in rows]), np.array(mean)

    fig, ax = _subplots(figsize=(7, 4))
    for number, name in enumerate(names):
        x, mean = series("kdtree", name)
        if x.size:
            ax.plot(x, mean, "--", color="grey", linewidth=0.8, label="kd-tree [14]" if number == 0 else None)
    for name in names:
        x, mean = series("forest", name)
        if x.size:
            ax.plot(x, mean, "o-", markersize=3, label=name)  # no std bands: with 7 objects they hide the lines
    for intro in p3.get("introductions", []):
        ax.axvline(intro["generation"], color="k", linestyle=":", linewidth=0.8)
        ax.annotate(", ".join(intro["objects"]), (intro["generation"], 1), xycoords=("data", "axes fraction"),
                    rotation=90, va="top", ha="right", fontsize=7)
    ax.set_xlabel("generation")
    ax.set_ylabel("epsilon before post-optimisation (mm)")
    ax.set_ylim(bottom=0)
    ax.set_title("P.2 / P.3: positioning error of R per object")
    ax.legend(fontsize=7, ncol=2)
    ax.grid(alpha=0.3)
    integer_generations(ax)
    figures["epsilon_per_object.png"] = fig

    stars = [r for r in records if r["heuristic"] == "rstar"]
    if stars:
        generation = stars[0]["generation"]
        plain = {r["object"]["name"]: r for r in records
                 if r["heuristic"] == "forest" and r["generation"] == generation}
        shown = [r["object"]["name"] for r in stars if r["object"]["name"] in plain]
        x = np.arange(len(shown))
        fig, axes = _subplots(1, 3, figsize=(12, 3.5))
        panels = (("error_before_m", 100, "Err (cm)"), ("quality", 1, "Q (Q1)"), ("time_s", 1, "Time (s)"))
        by_name = {r["object"]["name"]: r for r in stars}
        for ax, (field, scale, label) in zip(axes, panels, strict=True):
            for offset, source, name, colour in ((-0.2, plain, "R", "tab:blue"), (0.2, by_name, "R*", "tab:orange")):
                heights = [np.nan if source[o][field]["mean"] is None else scale * source[o][field]["mean"]
                           for o in shown]
                std = [np.nan if source[o][field]["std"] is None else scale * source[o][field]["std"] for o in shown]
                bars = ax.bar(x + offset, heights, 0.4, yerr=std, label=name, color=colour, capsize=2)
                # a missing bar says why: Q exists only for valid grasps
                for position, height in zip(x + offset, heights, strict=True):
                    if not np.isfinite(height):
                        ax.annotate("no valid grasp" if field == "quality" else "no data", (position, 0.02),
                                    xycoords=("data", "axes fraction"), rotation=90, ha="center", va="bottom",
                                    fontsize=7, color=colour)
                if source is by_name:  # R* bars that are really R's (fallback) are hatched
                    for bar, o in zip(bars, shown, strict=True):
                        if by_name[o]["fallback"]:
                            bar.set_hatch("//")
                            bar.set_alpha(0.5)
            ax.set_xticks(x)
            ax.set_xticklabels(shown, rotation=30, fontsize=8)
            ax.set_xlim(-0.6, len(shown) - 0.4)  # every object's slot, also where a bar is missing
            ax.set_title(label)
            ax.grid(alpha=0.3, axis="y")
        axes[0].legend()
        fell_back = [r["object"]["name"] for r in stars if r["fallback"]]
        fig.suptitle(f"P.4: R vs R* at generation {generation}"
                     + (f" (hatched: R* fell back to R on {', '.join(fell_back)})" if fell_back else ""))
        figures["rstar_vs_r.png"] = fig
    return figures


def plot_evaluation(records: list[dict], p3: dict, folder: Path | str) -> list[Path]:
    """Write the evaluation's PNG files (:func:`evaluation_figures`) into ``folder``; return their paths."""
    return _save_all(evaluation_figures(records, p3), folder)
