"""The paper's figures from evolved stores: Fig. 4, 6, 7, 8, 9, the P.5 check and ``paper.md``.

Input: the stores of ``gmctl evolve`` under one root, one folder per preset (``balanced``,
``balanced-random``, ``aggressive``, ``conservative``); ``balanced`` is the main evolution (with
the Fig. 8 introductions, the evaluations and R*), the others give Fig. 6 their |S_n|. A single
store counts as ``balanced``. Output in DIR, each figure as PNG and SVG with a CSV of the plotted
numbers beside it:

- ``fig4_manifold``: M_M of chosen generations on the PCA of the last one (shared axes), the
  experiences each generation consumed coloured by object, PC labels with the variance explained;
- ``fig6_new_samples``: |S_n| per generation of every evolution, scaled to N_i = 10^5 (|S_n| is
  proportional to N_i by Alg. 1, line 9, so evolutions with a smaller N_i compare);
- ``fig7_epsilon``: R's and the kd-tree's epsilon before post-optimisation per object and evaluated
  generation, mean with standard-error bars, one panel per object;
- ``fig8_epsilon``: the training and introduced objects in one plot, introductions marked;
- ``fig9_rstar``: the table of R against R* (Err, Q, time: mean +- sd), also in ``paper.md``;
- ``p5_physics``: R*'s grasps held in physics per object;
- ``paper.md``: each property's verdict and test beside the paper's number
  (:mod:`gmctl.report.paper_verdicts`).

The figures are drawn with matplotlib's object interface (``Figure``), no pyplot state.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator
from matplotlib.transforms import Bbox

from gmctl.errors import InputError
from gmctl.manifold.stability import StabilityCriterion, first_stable
from gmctl.report.axes import integer_generations
from gmctl.report.figure_files import save_csv, save_figure, save_text
from gmctl.report.metrics import generation_rows
from gmctl.report.paper_verdicts import p1_verdict, p2_p3_verdicts, p4_verdict, p5_verdict
from gmctl.report.projection import project_generations, spread
from gmctl.report.properties import experienced_objects
from gmctl.store import Store

#: The evolutions of Fig. 4 and 6, in the paper's order (a-d).
PRESET_ORDER = ("balanced", "balanced-random", "aggressive", "conservative")
MAIN = "balanced"
#: |S_n| of Fig. 6 is shown as if N_i were this.
REFERENCE_SAMPLES = 100_000
#: Manifold samples drawn per generation panel of Fig. 4.
FIG4_POINTS = 4000
#: Generation panels of Fig. 4.
FIG4_PANELS = 4


@dataclass
class PaperData:
    """What the figures are drawn from.

    Attributes
    ----------
    stores : dict of str -> Store
        Per preset; ``balanced`` is the main one.
    rows : dict of str -> list of dict
        ``gmctl.report/1`` rows per store.
    epsilon : list of dict
        ``gmctl.evaluation/1`` records of the main store's epsilon evaluations (the newest
        evaluation file per generation).
    experienced : dict of int -> list of str
        Objects each generation of the main store consumed experiences on.
    rstar : list of dict
        Records of the main store's newest ``rstar`` evaluation (Fig. 9 and P.5).
    """

    stores: dict
    rows: dict
    epsilon: list
    experienced: dict
    rstar: list = field(default_factory=list)

    @property
    def main(self) -> Store:
        return self.stores[MAIN]

    def introductions(self) -> dict[int, list[str]]:
        """Objects first planned on at a generation after the start (first consumed at g + 1)."""
        first: dict = {}
        for g in sorted(self.experienced):
            for name in self.experienced[g]:
                first.setdefault(name, g)
        start = min(first.values()) if first else None
        found: dict = {}
        for name, g in first.items():
            if g != start:
                found.setdefault(g - 1, []).append(name)
        return dict(sorted(found.items()))


def find_stores(root: Path | str) -> dict[str, Store]:
    """The stores under ``root`` (one folder per preset), or ``root`` itself as ``balanced``.

    Raises
    ------
    InputError
        No store there, or no ``balanced`` among several.
    """
    root = Path(root)
    if (root / "generations").is_dir():
        return {MAIN: Store(root)}
    found = {p.name: Store(p) for p in sorted(root.iterdir()) if (p / "generations").is_dir()} \
        if root.is_dir() else {}
    if not found:
        raise InputError(f"{root} holds no store (a folder with generations/); run gmctl evolve first "
                         "(make paper writes paper-store/<preset>/)")
    if MAIN not in found:
        raise InputError(f"{root} has stores {', '.join(found)} but no {MAIN}/, the main evolution; "
                         f"evolve it with gmctl evolve --store {root / MAIN}")
    return {name: found[name] for name in sorted(found, key=_preset_rank)}


def _preset_rank(name: str) -> tuple[int, str]:
    return (PRESET_ORDER.index(name) if name in PRESET_ORDER else len(PRESET_ORDER), name)


def gather(stores: dict[str, Store]) -> PaperData:
    """Read the rows, evaluations and R* records of the stores."""
    main = stores[MAIN]
    newest = {}
    for evaluation in main.evaluations("epsilon"):
        newest[evaluation.generation] = evaluation  # sorted by generation then time: the last wins
    epsilon = [r for g in sorted(newest) for r in newest[g].records]
    rstar = main.evaluations("rstar")
    return PaperData(stores=stores, rows={name: generation_rows(s) for name, s in stores.items()},
                     epsilon=epsilon, experienced=experienced_objects(main),
                     rstar=list(rstar[-1].records) if rstar else [])


# ---------------------------------------------------------------------------- output helpers
def _save(fig: Figure, folder: Path, stem: str, header: list, rows: list) -> list[Path]:
    """``stem.png``, ``stem.svg`` and ``stem.csv`` (the plotted numbers) in ``folder``, each atomically.

    The figures use the constrained layout, which already fits the canvas to the artists (no
    ``bbox_inches="tight"``: its extra pass would lay the figure out again); the SVG reuses the
    layout the PNG computed (the same in inches at any dpi), so each figure is laid out once.
    """
    written = []
    for ext in ("png", "svg"):
        written.append(save_figure(fig, folder / f"{stem}.{ext}", dpi=120))
        fig.set_layout_engine("none")  # keep the positions just computed
    written.append(save_csv(folder / f"{stem}.csv", header, rows))
    return written


def _new_samples(rows: list[dict]) -> dict[int, float]:
    """|S_n| by generation (after 0): what P.1 and the stability criterion judge."""
    return {r["generation"]: float(r["new_samples"]) for r in rows if r["generation"] > 0}


def first_phases(data: "PaperData") -> dict[str, dict[int, float]]:
    """|S_n| by generation of every store's first phase: the main store's before the first
    introduced object's experiences, the others' whole (what P.1 and Fig. 6's stable marks judge)."""
    introductions = data.introductions()
    first_intro = min(introductions) if introductions else None
    return {name: {g: v for g, v in _new_samples(rows).items() if name != MAIN or first_intro is None or g <= first_intro}
            for name, rows in data.rows.items()}


def _se(stat: dict) -> float:
    """Standard error of a ``{"mean", "std", "n"}`` (population std, so n - 1 corrects it)."""
    n = stat.get("n") or 0
    if stat.get("std") is None or n < 2:
        return float("nan")
    return float(stat["std"] * np.sqrt(n / (n - 1)) / np.sqrt(n))


# ---------------------------------------------------------------------------- the figures
def figure4(data: PaperData, folder: Path, panels: int = FIG4_PANELS) -> list[Path]:
    """Fig. 4: the manifold of chosen generations on the PCA of the last one, shared axes."""
    store = data.main
    indices = [r["generation"] for r in data.rows[MAIN]]
    chosen = [indices[i] for i in spread(len(indices), panels)]
    projection = project_generations(store, chosen, max_points=FIG4_POINTS)
    fig = Figure(figsize=(3.2 * len(chosen) + 1.2, 3.4), layout="constrained")
    axes = fig.subplots(1, len(chosen), sharex=True, sharey=True, squeeze=False)[0]
    colours: dict = {}
    palette = ("tab:red", "tab:blue", "tab:green", "tab:purple", "tab:orange", "tab:brown")
    csv_rows = []
    for ax, panel in zip(axes, projection.panels, strict=True):
        index, xy = panel.generation.index, panel.samples
        ax.scatter(xy[:, 0], xy[:, 1], s=1, alpha=0.25, color="0.45", rasterized=True)
        csv_rows += [[index, "manifold", "", f"{a:.5f}", f"{b:.5f}"] for a, b in xy]
        if panel.experiences.shape[0]:
            names = np.asarray(store.experiences_of(panel.generation.info).object)  # row for row
            e = panel.experiences
            for name in dict.fromkeys(names.tolist()):
                colour = colours.setdefault(name, palette[len(colours) % len(palette)])
                mine = names == name
                ax.scatter(e[mine, 0], e[mine, 1], s=14, color=colour, edgecolor="k", linewidth=0.3,
                           label=name if name not in {h.get_label() for h in ax.collections} else None)
                csv_rows += [[index, "experience", name, f"{a:.5f}", f"{b:.5f}"] for a, b in e[mine]]
        ax.set_title(f"generation {index}")
        ax.set_xlabel(projection.axis_label(0))
        ax.grid(alpha=0.3)
    axes[0].set_ylabel(projection.axis_label(1))
    handles: dict = {}
    for ax in axes:
        for handle, label in zip(*ax.get_legend_handles_labels(), strict=True):
            handles.setdefault(label, handle)
    if handles:
        # "outside": the constrained layout keeps room for it right of the panels
        fig.legend(list(handles.values()), list(handles), loc="outside right center",
                   title="experiences\nconsumed by the\ngeneration's dream", fontsize=8, title_fontsize=8)
    fig.suptitle(f"Fig. 4: M_M projected on the PCA of generation {chosen[-1]} "
                 f"({100 * projection.pca.explained_variance_ratio_.sum():.0f}% of the variance in 2 PCs)")
    return _save(fig, folder, "fig4_manifold", ["generation", "kind", "object", "pc1", "pc2"], csv_rows)


def figure6(data: PaperData, folder: Path, criterion: StabilityCriterion = StabilityCriterion()) -> list[Path]:
    """Fig. 6: |S_n| per generation of every evolution, scaled to N_i = 10^5, each one's stable
    generation (``criterion``, in hindsight over its first phase) marked by a triangle."""
    fig = Figure(figsize=(7.5, 4.6), layout="constrained")
    ax = fig.subplots()
    csv_rows = []
    introductions = data.introductions()
    phases = first_phases(data)
    for name, rows in data.rows.items():
        rows = [r for r in rows if r["generation"] > 0]
        if not rows:
            continue
        n_samples = data.stores[name].generations()[0].n_samples
        scale = REFERENCE_SAMPLES / n_samples
        x = [r["generation"] for r in rows]
        y = [scale * r["new_samples"] for r in rows]
        generations = sorted(phases[name])
        position = first_stable([phases[name][g] for g in generations], criterion)
        stable = None if position is None else generations[position - 1]
        label = (name + ("" if n_samples == REFERENCE_SAMPLES else f" (N_i = {n_samples}, scaled)")
                 + (", not stable" if stable is None else f", stable from {stable}"))
        (line,) = ax.plot(x, y, "-", marker="o", markersize=2, linewidth=1, label=label)
        if stable is not None:
            ax.plot([stable], [y[x.index(stable)]], "v", markersize=9, color=line.get_color(), markeredgecolor="k")
        csv_rows += [[name, n_samples, r["generation"], r["new_samples"], r["experiences"], f"{v:.1f}"]
                     for r, v in zip(rows, y, strict=True)]
    for g, names in introductions.items():
        ax.axvline(g + 1, color="k", linestyle=":", linewidth=0.8)
        ax.annotate(f"{', '.join(names)} ({MAIN})", (g + 1, 0.98), xycoords=("data", "axes fraction"),
                    rotation=90, va="top", ha="right", fontsize=7)
    integer_generations(ax)
    ax.set_xlabel("generation")
    ax.set_ylabel("|S_n| (new samples, per 10^5 manifold samples)")
    ax.set_ylim(bottom=0)
    ax.set_title("Fig. 6: new samples per generation (triangles: stable from, criterion in paper.md)")
    # below the axes: inside, the legend hid the curves and the introductions' labels
    ax.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=2, frameon=False)
    ax.grid(alpha=0.3)
    return _save(fig, folder, "fig6_new_samples",
                 ["store", "n_i", "generation", "new_samples", "experiences", "new_samples_per_1e5"], csv_rows)


def _epsilon_series(records: list[dict], kind: str, name: str) -> tuple[np.ndarray, np.ndarray, np.ndarray, list]:
    rows = sorted((r for r in records if r["heuristic"] == kind and r["object"]["name"] == name),
                  key=lambda r: r["generation"])
    x = np.array([r["generation"] for r in rows])
    mean = np.array([np.nan if r["error_before_m"]["mean"] is None else 1000 * r["error_before_m"]["mean"]
                     for r in rows])
    se = np.array([1000 * _se(r["error_before_m"]) for r in rows])
    return x, mean, se, rows


def figure7(data: PaperData, folder: Path) -> list[Path]:
    """Fig. 7: epsilon of R and the kd-tree per object and generation, standard-error bars."""
    names = list(dict.fromkeys(r["object"]["name"] for r in data.epsilon))
    trained = {n for objs in data.experienced.values() for n in objs}
    columns = 3
    lines = max(1, int(np.ceil(len(names) / columns)))
    fig = Figure(figsize=(4 * columns, 3 * lines), layout="constrained")
    axes = fig.subplots(lines, columns, sharex=True, squeeze=False).ravel()
    csv_rows = []
    for ax, name in zip(axes[:len(names)], names, strict=True):  # the spare panels are hidden below
        for kind, style, colour, label in (("forest", "o-", "tab:blue", "R"), ("kdtree", "s--", "0.5", "kd-tree [14]")):
            x, mean, se, rows = _epsilon_series(data.epsilon, kind, name)
            if x.size:
                ax.errorbar(x, mean, yerr=se, fmt=style, color=colour, markersize=3, capsize=2, linewidth=1,
                            label=label)
                csv_rows += [[name, kind, r["generation"], f"{m:.4f}", f"{s:.4f}", r["error_before_m"]["n"]]
                             for r, m, s in zip(rows, mean, se, strict=True)]
        ax.set_title(name + (" (trained)" if name in trained else ""))
        ax.set_ylim(bottom=0)
        integer_generations(ax)
        ax.grid(alpha=0.3)
    for ax in axes[len(names):]:
        ax.set_visible(False)
    for ax in axes[::columns]:
        ax.set_ylabel("epsilon (mm)")
    for ax in axes[max(0, len(names) - columns):len(names)]:  # the lowest panel of each column
        ax.xaxis.set_tick_params(labelbottom=True)
        ax.set_xlabel("generation")
    axes[0].legend(fontsize=8)
    grasps = data.epsilon[0]["grasps"] if data.epsilon else 0
    fig.suptitle(f"Fig. 7: positioning error before post-optimisation, mean and standard error of {grasps} "
                 "planned grasps per object and generation")
    return _save(fig, folder, "fig7_epsilon", ["object", "heuristic", "generation", "mean_mm", "se_mm", "n"],
                 csv_rows)


def figure8(data: PaperData, folder: Path) -> list[Path]:
    """Fig. 8: epsilon of R on the training and introduced objects, introductions marked."""
    introductions = data.introductions()
    trained = list(dict.fromkeys(n for g in sorted(data.experienced) for n in data.experienced[g]))
    fig = Figure(figsize=(8, 4), layout="constrained")
    ax = fig.subplots()
    csv_rows = []
    for name in trained:
        x, mean, se, rows = _epsilon_series(data.epsilon, "forest", name)
        if x.size:
            ax.errorbar(x, mean, yerr=se, fmt="o-", markersize=3, capsize=2, linewidth=1, label=name)
            csv_rows += [[name, "forest", r["generation"], f"{m:.4f}", f"{s:.4f}"] for r, m, s in zip(rows, mean, se, strict=True)]
    # marked where Fig. 6 marks them: the first generation dreamt from the object's experiences
    for g, names in introductions.items():
        ax.axvline(g + 1, color="k", linestyle=":", linewidth=0.8)
        ax.annotate(f"{', '.join(names)} first experienced", (g + 1, 0.98), xycoords=("data", "axes fraction"),
                    rotation=90, va="top", ha="right", fontsize=8)
    integer_generations(ax)
    ax.set_xlabel("generation")
    ax.set_ylabel("epsilon before post-optimisation (mm)")
    ax.set_ylim(bottom=0)
    ax.set_title("Fig. 8: R's positioning error on the training objects, new objects introduced (--introduce)")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    return _save(fig, folder, "fig8_epsilon", ["object", "heuristic", "generation", "mean_mm", "se_mm"], csv_rows)


def fig9_rows(data: PaperData) -> list[list]:
    """The Fig. 9 table: object, heuristic, Err (cm), Q and time (s) as mean and sd, fallback."""
    rows = []
    for r in data.rstar:
        if r.get("schema") != "gmctl.evaluation/1":
            continue
        label = "R" if r["heuristic"] == "forest" else ("R* -> R" if r["fallback"] else "R*")
        e, q, t = r["error_before_m"], r["quality"], r["time_s"]
        rows.append([r["object"]["name"], label, _num(e["mean"], 100), _num(e["std"], 100), _num(q["mean"]),
                     _num(q["std"]), _num(t["mean"]), _num(t["std"]), _num(t["median"]), r["valid"], r["grasps"]])
    return rows


FIG9_HEADER = ["object", "heuristic", "err_cm_mean", "err_cm_sd", "q_mean", "q_sd", "time_s_mean", "time_s_sd",
               "time_s_median", "valid", "grasps"]


def _pm(mean: str, sd: str) -> str:
    """``mean ± sd`` of two formatted numbers; '-' when there is no mean (e.g. no valid grasp for Q)."""
    return "-" if mean == "" else f"{mean} ± {sd}"


def _num(value: Any, scale: float = 1.0) -> str:
    return "" if value is None else f"{scale * value:.3f}"


def figure9(data: PaperData, folder: Path) -> list[Path]:
    """Fig. 9: the table of R against R* as an image (and CSV)."""
    rows = fig9_rows(data)
    fig = Figure(figsize=(8, 0.5 + 0.22 * (1 + max(1, len(rows)))), layout="constrained")
    ax = fig.subplots()
    ax.axis("off")
    cells = [[r[0], r[1], _pm(r[2], r[3]), _pm(r[4], r[5]), _pm(r[6], r[7]), f"{r[9]}/{r[10]}"]
             for r in rows] or [["-"] * 6]
    table = ax.table(cellText=cells, colLabels=["object", "heuristic", "Err (cm)", "Q", "Time (s)", "valid"],
                     loc="upper center", cellLoc="center", bbox=Bbox.from_bounds(0, 0, 1, 1))
    table.auto_set_font_size(False)
    table.set_fontsize(8)
    for (line, _), cell in table.get_celld().items():
        if line > 0 and rows and rows[line - 1][1] != "R":
            cell.set_facecolor("0.9")  # R* shaded, as in the paper
    generation = next((r["generation"] for r in data.rstar if "generation" in r), None)
    ax.set_title(f"Fig. 9: R against R* (shaded) at generation {generation}, mean ± sd", fontsize=9)
    return _save(fig, folder, "fig9_rstar", FIG9_HEADER, rows)


def figure_p5(data: PaperData, folder: Path) -> list[Path]:
    """P.5: R*'s grasps that held in physics, per object."""
    trials = [r for r in data.rstar if r.get("schema") == "gmctl.rstar_physics/1"]
    fig = Figure(figsize=(6, 3.2), layout="constrained")
    ax = fig.subplots()
    names = [t["object"]["name"] for t in trials]
    x = np.arange(len(names))
    ax.bar(x, [t["grasps"] for t in trials], 0.6, color="0.85", label="trials")
    ax.bar(x, [t["successes"] for t in trials], 0.6, color="tab:green", label="held")
    ax.set_xticks(x)
    ax.yaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_ylim(0, 1.35 * max([t["grasps"] for t in trials], default=1))  # room for the legend
    ax.set_ylabel("trials (plan until valid, then physics)")
    total = sum(t["grasps"] for t in trials)
    held = sum(t["successes"] for t in trials)
    ax.set_title(f"P.5: R*'s grasps in the physics check: {held} of {total} held (paper, real robot: 27 of 30)",
                 fontsize=9)
    ax.legend(fontsize=8, loc="upper right", ncol=2)
    ax.grid(alpha=0.3, axis="y")
    ax.set_xticklabels([f"{label}\n{np.mean(t['plans']):.1f} plans/trial" for label, t in
                        zip([n + (" (R)" if t["fallback"] else "") for n, t in zip(names, trials, strict=True)], trials, strict=True)],
                       fontsize=8)
    rows = [[t["object"]["name"], t["heuristic_used"], t["grasps"], t["successes"], f"{np.mean(t['plans']):.2f}",
             ";".join(f"{k}={v}" for k, v in t["reasons"].items())] for t in trials]
    return _save(fig, folder, "p5_physics", ["object", "heuristic_used", "trials", "held", "plans_per_trial",
                                             "failures"], rows)


# ---------------------------------------------------------------------------- paper.md
def verdicts(data: PaperData, criterion: StabilityCriterion = StabilityCriterion()) -> dict:
    """The five verdicts (:mod:`gmctl.report.paper_verdicts`) from the gathered data."""
    p2, p3 = p2_p3_verdicts(data.epsilon, data.experienced)
    return {"p1": p1_verdict(first_phases(data), criterion), "p2": p2, "p3": p3, "p4": p4_verdict(data.rstar),
            "p5": p5_verdict([r for r in data.rstar if r.get("schema") == "gmctl.rstar_physics/1"])}


def _word(holds: bool | None) -> str:
    return "not enough data" if holds is None else ("holds" if holds else "does not hold")


def paper_markdown(data: PaperData, found: dict, figures: list[Path]) -> str:
    """``paper.md``: the verdicts beside the paper's numbers, the Fig. 9 table, the figure files."""
    lines = ["# The paper's properties in this run", "",
             "Stores: " + ", ".join(f"{n} ({len(rows) - 1} generations, N_i = "
                                    f"{data.stores[n].generations()[0].n_samples})" for n, rows in data.rows.items()),
             ""]
    titles = {"p1": "P.1 |S_n| decreases", "p2": "P.2 R's positioning error decreases",
              "p3": "P.3 earlier objects do not deteriorate", "p4": "P.4 R* as good as R and faster",
              "p5": "P.5 R*'s grasps are stable"}
    for key in ("p1", "p2", "p3", "p4", "p5"):
        v = found[key]
        lines += [f"## {titles[key]}: {_word(v['holds'])}", "", f"- test: {v['test']}", f"- ours: {v['ours']}",
                  f"- paper: {v['paper']}", ""]
    rows = fig9_rows(data)
    if rows:
        lines += ["## Fig. 9", "", "| object | heuristic | Err (cm) | Q | Time (s) | valid |",
                  "|---|---|---|---|---|---|"]
        lines += [f"| {r[0]} | {r[1]} | {_pm(r[2], r[3])} | {_pm(r[4], r[5])} | {_pm(r[6], r[7])} | {r[9]}/{r[10]} |"
                  for r in rows]
        lines.append("")
    lines += ["## Files", ""] + [f"- {p.name}" for p in figures if p.suffix == ".png"] + [""]
    return "\n".join(lines)


def write_paper(root: Path | str, folder: Path | str) -> dict:
    """Write every figure and ``paper.md`` into ``folder`` from the stores under ``root``.

    Returns
    -------
    dict
        ``gmctl.paper/1``: the folder, the files written and the five verdicts.

    Raises
    ------
    InputError
        No store, or the main store has no epsilon evaluation (run gmctl evolve --evaluate-every K).
    """
    data = gather(find_stores(root))
    if not data.epsilon:
        raise InputError(f"the store {data.main.root} has no evaluations; evolve it with "
                         "gmctl evolve --evaluate-every K (Fig. 7 and 8 need them)")
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    written = []
    for draw in (figure4, figure6, figure7, figure8, figure9, figure_p5):
        written += draw(data, folder)
    found = verdicts(data)
    written.append(save_text(folder / "paper.md", paper_markdown(data, found, written)))
    return {"schema": "gmctl.paper/1", "folder": str(folder), "files": [str(p) for p in written],
            "stores": {name: str(s.root) for name, s in data.stores.items()},
            "verdicts": {k: {"holds": v["holds"], "test": v["test"], "ours": v["ours"], "paper": v["paper"]}
                         for k, v in found.items()}}
