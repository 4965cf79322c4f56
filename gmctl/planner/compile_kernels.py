"""Compile gmctl's numba kernels once, or load them from numba's cache: ``python -m gmctl.planner.compile_kernels``.

``make install`` runs it, so that the first plan after an install does not spend seconds
compiling: the Q1 facet scan (:mod:`gmctl.grasp.facet_kernel`), the forest's prediction
(:mod:`gmctl.heuristic.forest_kernel`) and the post-optimisation (:mod:`gmctl.planner.lm_kernel`).
"""

from __future__ import annotations

from gmctl.grasp import facet_kernel
from gmctl.heuristic import forest_kernel
from gmctl.planner import lm_kernel


def compile_kernels() -> None:
    """Compile (or load) every kernel for the arrays the planner gives it."""
    facet_kernel.compile_kernel()
    forest_kernel.compile_kernel()
    lm_kernel.compile_kernel()


if __name__ == "__main__":
    compile_kernels()
