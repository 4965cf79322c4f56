"""Figures of the report: one row per generation, and the trends behind P.1 and P.2."""

from __future__ import annotations

import math

import numpy as np


def generation_rows(store) -> list[dict]:
    """One record per generation (``gmctl.report/1``), oldest first.

    Each has ``generation``, ``samples`` (|M_M|), ``experiences`` (pending experiences
    consumed), ``new_samples`` (|S_n|), ``components`` (GMM m), ``holdout_error_m`` (R's
    positioning error on 1000 held-out manifold configurations) and
    ``kdtree_holdout_error_m`` (the kd-tree baseline on the same ones), ``seed``, ``created``.
    """
    rows = []
    for info in store.generations():
        stats = info.stats
        rows.append({
            "schema": "gmctl.report/1",
            "generation": info.index,
            "samples": info.n_samples,
            "experiences": int(stats.get("experiences", info.n_experiences)),
            "new_samples": int(stats.get("new_samples", 0)),
            "components": int(stats.get("components", 0)),
            "holdout_error_m": _finite_or_none(stats.get("holdout_error_m")),
            "kdtree_holdout_error_m": _finite_or_none(stats.get("kdtree_holdout_error_m")),
            "seed": info.seed,
            "created": info.created,
        })
    return rows


def _finite_or_none(value):
    if value is None:
        return None
    value = float(value)
    return value if math.isfinite(value) else None


def slope(xs, ys) -> float | None:
    """Least-squares slope of ``ys`` against ``xs``, None and non-finite ``ys`` dropped.

    None for fewer than 2 points left, or fewer than 2 distinct ``xs`` among them.
    """
    points = [(x, y) for x, y in zip(xs, ys) if y is not None and math.isfinite(y)]
    if len(points) < 2 or len({x for x, _ in points}) < 2:
        return None
    x, y = np.array(points, dtype=float).T
    return float(np.polyfit(x, y, 1)[0])


def trend(values) -> float | None:
    """Least-squares slope of ``values`` against their index (None for fewer than 2 finite)."""
    values = list(values)
    return slope(range(len(values)), values)


def properties(rows: list[dict]) -> dict:
    """The evidence of P.1 and P.2 from the generation rows.

    P.1: |S_n| falls as the manifold evolves (slope of |S_n| over the evolved
    generations < 0). P.2: R's held-out error falls (slope < 0).

    Returns
    -------
    dict
        ``p1_new_samples_slope``, ``p1_holds``, ``p2_error_slope``, ``p2_holds``,
        ``first_error_m``, ``last_error_m`` (None where there are too few generations).
    """
    evolved = [r for r in rows if r["generation"] > 0]
    p1 = trend([r["new_samples"] for r in evolved])
    p2 = trend([r["holdout_error_m"] for r in rows])
    errors = [r["holdout_error_m"] for r in rows if r["holdout_error_m"] is not None]
    return {"schema": "gmctl.properties/1",
            "generations": len(rows),
            "p1_new_samples_slope": p1, "p1_holds": None if p1 is None else bool(p1 < 0),
            "p2_error_slope": p2, "p2_holds": None if p2 is None else bool(p2 < 0),
            "first_error_m": errors[0] if errors else None,
            "last_error_m": errors[-1] if errors else None}
