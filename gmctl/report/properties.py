"""The properties P.2, P.3 and P.4 from evaluation records: each verdict with its test.

``gmctl.report.evaluate`` plans the grasps and writes one ``gmctl.evaluation/1`` record per
generation, object and heuristic; this module reads such records (with their per-grasp
``values``) and decides, with the tests of ``gmctl.report.verdicts``:

- P.2: R's epsilon per object falls over the generations (Mann-Kendall trend);
- P.3: an earlier object's epsilon does not rise after a new object is introduced
  (one-sided Mann-Whitney and the rise's CI), and the new object's falls;
- P.4: R* plans as well as R (TOST on Err and Q1) and faster (the time ratio's CI).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from gmctl.report.metrics import slope as _slope
from gmctl.report.verdicts import (
    NOT_ENOUGH,
    NOT_SHOWN,
    SHOWN,
    combine,
    decision_holds,
    equivalent,
    faster,
    no_rise,
    trend_falls,
)

if TYPE_CHECKING:  # annotations only
    from gmctl.store import Store

#: P.3: an earlier object's epsilon "does not rise" when no significant rise is found (one-sided
#: Mann-Whitney, per-grasp epsilon after vs before an introduction) and the rise's bootstrap CI
#: stays below this (m).
P3_RISE_TOLERANCE_M = 1e-3
#: P.4: R*'s mean Q1 counts as equal to R's when TOST puts the difference within +- this share of
#: R's mean Q1 ...
P4_QUALITY_TOLERANCE = 0.1
#: ... and its mean epsilon within +- this (m) of R's.
P4_ERROR_MARGIN_M = 2e-3


def experienced_objects(store: Store) -> dict[int, list[str]]:
    """The objects each generation's dream experienced (from its consumed batches), per generation."""
    found: dict[int, list[str]] = {}
    for info in store.generations():
        names: Any = store.load_experiences(list(info.consumed)).object if info.consumed else []
        found[info.index] = sorted({str(n) for n in np.asarray(names)})
    return found


def _all_or_none(verdicts: list) -> bool | None:
    known = [v for v in verdicts if v is not None]
    return None if not known else all(known)


def _series(records: list[dict], kind: str, name: str) -> dict:
    """{generation: mean epsilon before} of heuristic ``kind`` on object ``name``."""
    return {r["generation"]: r["error_before_m"]["mean"] for r in records
            if r["heuristic"] == kind and r["object"]["name"] == name}


def _values(records: list[dict], kind: str, name: str, generations: Any, field: str = "error_before_m") -> list:
    """Per-grasp values of ``field`` of heuristic ``kind`` on ``name`` at the given generations."""
    out = []
    for r in records:
        if r["heuristic"] == kind and r["object"]["name"] == name and r["generation"] in generations:
            out += list(r.get("values", {}).get(field, []))
    return out


def evaluation_properties(records: list[dict], experienced: dict[int, list[str]],
                          rise_tolerance_m: float = P3_RISE_TOLERANCE_M,
                          quality_tolerance: float = P4_QUALITY_TOLERANCE,
                          error_margin_m: float = P4_ERROR_MARGIN_M) -> dict:
    """The verdicts of P.2, P.3 and P.4 from evaluation records (tests of ``gmctl.report.verdicts``).

    Parameters
    ----------
    records : list of dict
        ``gmctl.evaluation/1`` records of some generations (with their per-grasp ``values``).
    experienced : dict of int -> list of str
        Objects each generation experienced (:func:`experienced_objects`), every generation.
    rise_tolerance_m, quality_tolerance, error_margin_m : float
        See :data:`P3_RISE_TOLERANCE_M`, :data:`P4_QUALITY_TOLERANCE`, :data:`P4_ERROR_MARGIN_M`.

    Returns
    -------
    dict
        ``p2``: per object R's mean epsilon over the evaluated generations: the least-squares
        slope (a figure), ``falls`` (Mann-Kendall trend verdict, ``test``), whether the object was
        experienced (``trained``); ``holds`` / ``training_objects_hold`` / ``other_objects_hold``
        and their ``decision``.
        ``p3``: per object introduced after the first experiences (``introductions``), each
        earlier object's per-grasp epsilon at the last evaluated generation before the
        introduction against all evaluated generations from it on: no significant rise
        (one-sided Mann-Whitney) and the rise's CI within ``rise_tolerance_m`` (``test``);
        ``rise_m`` is the rise of the mean. The new objects' epsilon trend (``falls``).
        ``p4``: per object R vs R* at the generation evaluated with R*: Err and Q equal within
        margins (TOST), time lower (bootstrap CI of the mean-time ratio); None without R*.
        ``holds`` fields are True (shown) / False (not shown) / None (not enough data).
    """
    generations = sorted({r["generation"] for r in records})
    names = list(dict.fromkeys(r["object"]["name"] for r in records))
    last = generations[-1] if generations else -1
    trained_names = {o for g, objs in experienced.items() if g <= last for o in objs}

    p2_objects = []
    for name in names:
        series = _series(records, "forest", name)
        if not series:
            continue
        kd = [v for v in _series(records, "kdtree", name).values() if v is not None]
        slope = _slope(list(series), list(series.values()))
        first, final = series[min(series)], series[max(series)]
        kd_m = float(np.mean(kd)) if kd else None
        verdict = trend_falls([series[g] for g in sorted(series)], f"R's epsilon on {name}")
        p2_objects.append({
            "object": name, "trained": name in trained_names, "generations": len(series),
            "slope_m_per_generation": slope, "first_m": first, "last_m": final, "kdtree_m": kd_m,
            "falls": verdict.holds, "test": verdict.to_dict(),
            "beats_kdtree": None if final is None or kd_m is None else bool(final < kd_m),
        })
    training = combine([o["test"]["decision"] for o in p2_objects if o["trained"]])
    others = combine([o["test"]["decision"] for o in p2_objects if not o["trained"]])
    both = combine([training, others])
    p2 = {"holds": decision_holds(both), "training_objects_hold": decision_holds(training),
          "other_objects_hold": decision_holds(others), "decision": both,
          "training_objects_decision": training, "other_objects_decision": others, "objects": p2_objects}

    first_seen: dict = {}
    for g in sorted(experienced):
        for o in experienced[g]:
            first_seen.setdefault(o, g)
    start = min(first_seen.values()) if first_seen else None
    introductions = []
    for g in sorted({v for v in first_seen.values() if v != start}):
        new = sorted(o for o, v in first_seen.items() if v == g)
        earlier_names = [n for n in names if first_seen.get(n, g) < g]
        before = [x for x in generations if x < g]
        window = [x for x in generations if x >= (before[-1] if before else g)]
        after = [x for x in generations if x >= g]
        earlier = []
        for name in earlier_names:
            series = _series(records, "forest", name)
            xs = [x for x in window if x in series]
            slope = _slope(xs, [series[x] for x in xs])
            verdict = no_rise(_values(records, "forest", name, before[-1:]),
                              _values(records, "forest", name, after), rise_tolerance_m,
                              f"{name}'s epsilon after generation {g}")
            earlier.append({"object": name, "slope_m_per_generation": slope, "rise_m": verdict.effect,
                            "holds": verdict.holds, "test": verdict.to_dict()})
        adapting = []
        for name in (n for n in new if n in names):
            series = _series(records, "forest", name)
            xs = [x for x in window if x in series]
            slope = _slope(xs, [series[x] for x in xs])
            verdict = trend_falls([series[x] for x in xs], f"{name}'s epsilon")
            adapting.append({"object": name, "slope_m_per_generation": slope, "falls": verdict.holds,
                             "test": verdict.to_dict()})
        decision = combine([e["test"]["decision"] for e in earlier])
        introductions.append({"generation": g, "objects": new, "window": window, "earlier": earlier,
                              "new": adapting, "holds": decision_holds(decision), "decision": decision})
    p3_decision = combine([i["decision"] for i in introductions])
    p3 = {"holds": decision_holds(p3_decision), "decision": p3_decision, "rise_tolerance_m": rise_tolerance_m,
          "introductions": introductions,
          "experienced": [{"generation": g, "objects": experienced[g]} for g in sorted(experienced)]}

    p4 = None
    rstar_records = [r for r in records if r["heuristic"] == "rstar"]
    if rstar_records:
        rows = []
        for star in rstar_records:
            plain = next((r for r in records if r["heuristic"] == "forest" and r["generation"] == star["generation"]
                          and r["object"]["name"] == star["object"]["name"]), None)
            tests: dict = {}
            if plain is not None and not star["fallback"]:
                name = star["object"]["name"]
                values, star_values = plain.get("values", {}), star.get("values", {})
                q_plain = plain["quality"]["mean"]
                tests["error"] = equivalent(values.get("error_before_m", []), star_values.get("error_before_m", []),
                                            error_margin_m, f"{name}: R*'s epsilon and R's")
                tests["quality"] = (equivalent(values.get("quality", []), star_values.get("quality", []),
                                               quality_tolerance * q_plain, f"{name}: R*'s Q1 and R's")
                                    if q_plain else None)
                tests["time"] = faster(values.get("time_s", []), star_values.get("time_s", []),
                                       f"{name}: R*'s planning time / R's")
            parts = [tests.get(k) for k in ("error", "quality", "time")]
            decisions = [NOT_ENOUGH if t is None else t.decision for t in parts]
            # all three must be shown: one not shown decides, else any missing one leaves it open
            decision = (NOT_SHOWN if NOT_SHOWN in decisions else NOT_ENOUGH if NOT_ENOUGH in decisions else SHOWN)
            error_equal, equal, quicker = (None if t is None else t.holds for t in parts)
            rows.append({"object": star["object"]["name"], "generation": star["generation"],
                         "known": not star["fallback"], "faster": quicker, "quality_equal": equal,
                         "error_equal": error_equal, "holds": decision_holds(decision), "decision": decision,
                         "tests": {k: (None if t is None else t.to_dict())
                                   for k, t in zip(("error", "quality", "time"), parts, strict=True)}})
        p4_decision = combine([r["decision"] for r in rows])
        p4 = {"holds": decision_holds(p4_decision), "decision": p4_decision, "quality_tolerance": quality_tolerance,
              "error_margin_m": error_margin_m, "objects": rows}
    return {"p2": p2, "p3": p3, "p4": p4}
