"""The manifold of chosen generations on one plane: the PCA of the newest of them (Fig. 4).

``report --plot`` (``manifold_pca.png``) and ``report --paper`` (Fig. 4) draw the same panels in
their own styles: a subsample of each generation's M_M and its experiences, projected on the first
two principal components of the newest generation shown, so that positions compare across panels.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Sequence

import numpy as np
from sklearn.decomposition import PCA

if TYPE_CHECKING:  # annotations only
    from gmctl.store import Store
    from gmctl.store.generations import Generation


@dataclass(frozen=True)
class ProjectedGeneration:
    """One panel: a generation's samples and experiences on the plane.

    Attributes
    ----------
    generation : Generation
    samples : np.ndarray, shape (k, 2)
        A uniform subsample of its manifold (at most the ``max_points`` asked for), in rad.
    experiences : np.ndarray, shape (e, 2)
        The experiences its dream consumed, row for row with ``generation.experience_joints``.
    """

    generation: Generation
    samples: np.ndarray
    experiences: np.ndarray


@dataclass(frozen=True)
class ManifoldProjection:
    """The panels and the PCA they share."""

    pca: PCA
    panels: list[ProjectedGeneration]

    def axis_label(self, component: int) -> str:
        """``"PC1 (42% of the variance, rad)"`` for ``component`` 0 or 1."""
        share = 100 * self.pca.explained_variance_ratio_[component]
        return f"PC{component + 1} ({share:.0f}% of the variance, rad)"


def spread(count: int, panels: int) -> list[int]:
    """At most ``panels`` positions in ``0 .. count - 1``, spread evenly, the first and the last
    included (fewer when ``count`` is small)."""
    return sorted({int(i) for i in np.linspace(0, count - 1, min(panels, count)).round()})


def project_generations(store: Store, indices: Sequence[int], max_points: int, seed: int = 0) -> ManifoldProjection:
    """The generations ``indices`` (ascending) of ``store`` on the PCA of the last one.

    Parameters
    ----------
    store : Store
    indices : sequence of int
        Generation numbers, oldest first; the last one's samples define the plane.
    max_points : int
        Samples drawn per panel (the manifold has up to 10^5).
    seed : int
        Seed of the subsampling.

    Returns
    -------
    ManifoldProjection
    """
    newest = store.load_generation(indices[-1])
    pca = PCA(n_components=2).fit(newest.samples)
    rng = np.random.default_rng(seed)
    panels = []
    for index in indices:
        generation = newest if index == newest.index else store.load_generation(index)
        samples = generation.samples
        shown = samples[rng.choice(samples.shape[0], min(max_points, samples.shape[0]), replace=False)]
        joints = generation.experience_joints
        experiences = pca.transform(joints) if joints.shape[0] else np.empty((0, 2))
        panels.append(ProjectedGeneration(generation, pca.transform(shown), experiences))
    return ManifoldProjection(pca, panels)
