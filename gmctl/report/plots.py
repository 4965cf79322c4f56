"""Plots of the report (matplotlib, Agg backend, PNG files).

- ``new_samples.png``: |S_n| per generation (P.1, paper Fig. 6).
- ``holdout_error.png``: R's and the kd-tree's held-out positioning error (P.2, Fig. 7).
- ``manifold_pca.png``: manifold samples of a few generations projected on the first two
  principal components of the newest generation (Fig. 4), experiences marked.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from gmctl.store.atomic import TEMP_PREFIX


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")  # files only: no display, never a window
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: Path) -> Path:
    temp = path.parent / f"{TEMP_PREFIX}{path.name}"
    fig.savefig(temp, dpi=110, bbox_inches="tight", format="png")
    temp.replace(path)
    return path


def plot_report(store, rows: list[dict], folder, max_panels: int = 6) -> list[Path]:
    """Write the report's PNG files into ``folder``; return their paths."""
    from sklearn.decomposition import PCA

    plt = _pyplot()
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    written = []
    generations = [r["generation"] for r in rows]

    fig, ax = plt.subplots(figsize=(6, 3.5))
    ax.plot(generations, [r["new_samples"] for r in rows], "o-")
    ax.set_xlabel("generation")
    ax.set_ylabel("|S_n| (new samples)")
    ax.set_title("P.1: new samples per generation")
    ax.grid(alpha=0.3)
    written.append(_save(fig, folder / "new_samples.png"))
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(6, 3.5))
    to_mm = lambda key: [np.nan if r[key] is None else 1000 * r[key] for r in rows]  # noqa: E731
    ax.plot(generations, to_mm("holdout_error_m"), "o-", label="forest R")
    ax.plot(generations, to_mm("kdtree_holdout_error_m"), "s--", color="grey", label="kd-tree [14]")
    ax.set_xlabel("generation")
    ax.set_ylabel("positioning error (mm)")
    ax.set_title("P.2: held-out error of the heuristic")
    ax.legend()
    ax.grid(alpha=0.3)
    written.append(_save(fig, folder / "holdout_error.png"))
    plt.close(fig)

    if rows:
        picks = sorted(set(np.linspace(0, len(rows) - 1, min(max_panels, len(rows))).round().astype(int)))
        newest = store.load_generation(rows[-1]["generation"])
        pca = PCA(n_components=2).fit(newest.samples)
        fig, axes = plt.subplots(1, len(picks), figsize=(3 * len(picks), 3), squeeze=False)
        rng = np.random.default_rng(0)
        for ax, pick in zip(axes[0], picks):
            generation = store.load_generation(rows[pick]["generation"])
            samples = generation.samples
            shown = samples[rng.choice(samples.shape[0], min(5000, samples.shape[0]), replace=False)]
            xy = pca.transform(shown)
            ax.scatter(xy[:, 0], xy[:, 1], s=1, alpha=0.3)
            experiences = generation.experience_joints
            if experiences.shape[0]:
                e = pca.transform(experiences)
                ax.scatter(e[:, 0], e[:, 1], s=12, color="tab:blue", edgecolor="k", linewidth=0.3)
            ax.set_title(f"generation {generation.index}")
            ax.set_xticks([])
            ax.set_yticks([])
        fig.suptitle(f"manifold on the PCA of generation {newest.index} "
                     f"({100 * pca.explained_variance_ratio_.sum():.0f}% of the variance)")
        written.append(_save(fig, folder / "manifold_pca.png"))
        plt.close(fig)
    return written
