"""Figures of the report: one row per generation, and the verdicts of P.1 and P.2.

The verdicts are statistical tests (``gmctl.report.verdicts``): Mann-Kendall on |S_n| over
the evolved generations (P.1) and on R's error on the fixed held-out set (P.2: 1000
uniform C_free configurations held out at the bootstrap, generation 0's hold-out, the same
for every generation), each with the last/first window ratio and its bootstrap CI. The
least-squares slopes are still reported, as figures, not as verdicts.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from gmctl.report.verdicts import trend_falls

if TYPE_CHECKING:  # annotations only
    from gmctl.store import Store


def generation_rows(store: Store) -> list[dict]:
    """One record per generation (``gmctl.report/1``), oldest first.

    Each has ``generation``, ``samples`` (|M_M|), ``experiences`` (pending experiences
    consumed), ``new_samples`` (|S_n|), ``components`` (GMM m), ``holdout_error_m`` (R's
    positioning error on 1000 held-out manifold configurations) and
    ``kdtree_holdout_error_m`` (the kd-tree baseline on the same ones), ``fixed_holdout_error_m``
    and ``kdtree_fixed_holdout_error_m`` (the same on generation 0's hold-out, one set for all
    generations; None in stores written before it was recorded), ``best_m`` (BIC's lowest m
    before the switching margin) and ``warm_start`` (EM started from the parent's mixture),
    ``seed``, ``created``.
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
            "fixed_holdout_error_m": _finite_or_none(stats.get("fixed_holdout_error_m")),
            "kdtree_fixed_holdout_error_m": _finite_or_none(stats.get("kdtree_fixed_holdout_error_m")),
            "best_m": (stats.get("bic_choice") or {}).get("best_m"),
            "warm_start": bool((stats.get("bic_choice") or {}).get("warm_started")),
            "seed": info.seed,
            "created": info.created,
        })
    return rows


def _finite_or_none(value: Any) -> float | None:
    if value is None:
        return None
    value = float(value)
    return value if math.isfinite(value) else None


def slope(xs: Sequence[float], ys: Sequence[float | None]) -> float | None:
    """Least-squares slope of ``ys`` against ``xs``, None and non-finite ``ys`` dropped.

    None for fewer than 2 points left, or fewer than 2 distinct ``xs`` among them.
    """
    points = [(x, y) for x, y in zip(xs, ys, strict=True) if y is not None and math.isfinite(y)]
    if len(points) < 2 or len({x for x, _ in points}) < 2:
        return None
    x, y = np.array(points, dtype=float).T
    return float(np.polyfit(x, y, 1)[0])


def trend(values: Any) -> float | None:
    """Least-squares slope of ``values`` against their index (None for fewer than 2 finite)."""
    values = list(values)
    return slope(range(len(values)), values)


def properties(rows: list[dict]) -> dict:
    """The evidence of P.1 and P.2 from the generation rows.

    P.1: |S_n| falls as the manifold evolves (over the evolved generations, n >= 1).
    P.2: R's error on the fixed held-out set falls (all generations). Both by
    :func:`gmctl.report.verdicts.trend_falls`.

    Returns
    -------
    dict
        ``p1`` and ``p2`` (verdict dicts), ``p1_holds`` / ``p2_holds`` (True shown, False not
        shown, None not enough data), ``p1_new_samples_slope``, ``p2_error_slope`` (least-squares
        figures), ``components_sequence`` (m per generation, 0 for the uniform generation 0),
        ``first_error_m``, ``last_error_m`` (fixed held-out set).
    """
    evolved = [r for r in rows if r["generation"] > 0]
    sizes = [r["new_samples"] for r in evolved]
    errors_all = [r.get("fixed_holdout_error_m") for r in rows]
    p1_verdict = trend_falls(sizes, "|S_n|")
    p2_verdict = trend_falls(errors_all, "R's error on the fixed held-out set")
    errors = [e for e in errors_all if e is not None]
    return {"schema": "gmctl.properties/1",
            "generations": len(rows),
            "p1_new_samples_slope": trend(sizes), "p1_holds": p1_verdict.holds,
            "p2_error_slope": trend(errors_all), "p2_holds": p2_verdict.holds,
            "p1": p1_verdict.to_dict(), "p2": p2_verdict.to_dict(),
            "components_sequence": [r["components"] for r in rows],
            "first_error_m": errors[0] if errors else None,
            "last_error_m": errors[-1] if errors else None}
