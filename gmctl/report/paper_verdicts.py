"""The verdicts of P.1 to P.5 for ``gmctl report --paper``: every test in this one module.

Each function takes the plotted data and returns ``{"holds", "test", "ours", "paper"}``: the
verdict (True shown, False not shown, None not enough data), the test in words, our figure and
the paper's own. The tests are those of :mod:`gmctl.report.verdicts` (Mann-Kendall trends with
window-ratio effect sizes, Mann-Whitney no-rise, TOST equivalence, bootstrap time ratios), through
:func:`gmctl.report.properties.evaluation_properties` for P.2-P.4; P.5 is a binomial confidence
interval of the success share.
"""

from __future__ import annotations

from typing import Any

from scipy import stats

from gmctl.manifold.stability import StabilityCriterion, first_stable
from gmctl.report.properties import evaluation_properties
from gmctl.report.verdicts import ALPHA, combine, decision_holds, trend_falls

#: P.5 is shown when the lower end of the 95% Clopper-Pearson interval of the share of R*'s
#: trials that held is at least this (the paper's 27 of 30 gives [0.73, 0.98]).
P5_MIN_SHARE = 0.7
#: The paper's numbers (Sec. IV).
PAPER = {
    "p1": "|S_n| decreases for all four evolutions; stable after generations 73 (balanced), 67 (balanced, "
          "random |M_E|), 41 (aggressive) and 85 (conservative) (Fig. 4, 6)",
    "p2": "epsilon decreases for all six objects, the two training objects and the four others (Fig. 7)",
    "p3": "rivella_big introduced at 73, stable again at 99; disk then evolves until 126; the errors of the "
          "earlier objects do not increase (Fig. 8)",
    "p4": "Err and Q of R* equal to R's (e.g. rivella 0.42 vs 0.47 cm, Q 1.13 vs 1.13); planning time "
          "down by 2/3 to 3/4 (0.22-0.37 s vs 0.79-1.21 s) (Fig. 9)",
    "p5": "27 of 30 real pick-and-place trials succeeded, 3.0 to 12.2 plans per trial until a reachable grasp "
          "(Fig. 11)",
}


def _fmt(value: Any, spec: str, scale: float = 1.0) -> str:
    """``value * scale`` formatted by ``spec``, or '-' for None."""
    return "-" if value is None else format(scale * value, spec)


def p1_verdict(series_by_store: dict, criterion: StabilityCriterion = StabilityCriterion()) -> dict:
    """P.1: |S_n| falls in every evolution (a Mann-Kendall trend test per evolution).

    Parameters
    ----------
    series_by_store : dict of str -> dict of int -> float
        Per evolution (preset name), |S_n| per generation of its first phase (before any object
        was introduced).
    """
    stores, found = [], []
    for name, series in series_by_store.items():
        xs = sorted(series)
        values = [series[x] for x in xs]
        verdict = trend_falls(values, f"|S_n| of {name}")
        stable_after = first_stable(values, criterion)
        found.append(verdict)
        stores.append({"store": name, "generations": len(xs), "falls": verdict.holds, "test": verdict.to_dict(),
                       "stable_at": None if stable_after is None else xs[stable_after - 1]})
    ours = "; ".join(f"{s['store']}: {s['test']['sentence']}; stable from generation "
                     f"{'- (not within the run)' if s['stable_at'] is None else s['stable_at']}" for s in stores)
    return {"holds": decision_holds(combine(found)) if found else None,
            "test": f"one-sided Mann-Kendall trend of |S_n| over the generations before any introduction, "
                    f"p < {ALPHA:g}, and the last/first window ratio's bootstrap CI below 1, in every "
                    f"evolution; stable: {criterion.describe()}",
            "ours": ours or "-", "paper": PAPER["p1"], "stores": stores}


#: P.3 without an introduction to judge: an object introduced by evolve counts only once its
#: experiences reach a dream (the quick run introduces two, whose grasps may all fail).
NO_INTRODUCTION = ("no object experienced after the first ones (an introduced object counts once a dream "
                   "has consumed its experiences)")


def p2_p3_verdicts(records: list, experienced: dict) -> tuple[dict, dict]:
    """P.2 (R's epsilon falls on training and other objects) and P.3 (earlier objects' epsilon does not rise)."""
    found = evaluation_properties(records, experienced)
    p2, p3 = found["p2"], found["p3"]
    ours2 = "; ".join(f"{o['object']}{'*' if o['trained'] else ''} {_fmt(o['first_m'], '.1f', 1000)} -> "
                      f"{_fmt(o['last_m'], '.1f', 1000)} mm" for o in p2["objects"])
    v2 = {"holds": p2["holds"], "test": f"one-sided Mann-Kendall trend of R's mean epsilon (before "
                                       f"post-optimisation) over the evaluated generations, p < {ALPHA:g}, with "
                                       "the last/first window ratio's CI below 1, on every object (* = trained)",
          "ours": ours2, "paper": PAPER["p2"], "detail": p2}
    parts = []
    for intro in p3["introductions"]:
        rises = ", ".join(f"{e['object']} {_fmt(e['rise_m'], '+.2f', 1000)} mm" for e in intro["earlier"])
        parts.append(f"{', '.join(intro['objects'])} first experienced at generation {intro['generation']}: {rises}")
    v3 = {"holds": p3["holds"],
          "test": f"after each introduction no earlier object's per-grasp epsilon rises (one-sided "
                  f"Mann-Whitney, p >= {ALPHA:g}) and the bootstrap CI of the rise stays within "
                  f"{1000 * p3['rise_tolerance_m']:.1f} mm",
          "ours": "; ".join(parts) or NO_INTRODUCTION, "paper": PAPER["p3"], "detail": p3}
    return v2, v3


def _p4_part(test: dict | None, kind: str) -> str:
    """One of P.4's three tests in a few words: the time ratio the test judges (mean, with its CI),
    or whether Err / Q were shown equal."""
    if test is None:
        return f"{kind}: no data"
    if kind == "time":
        effect, ci = test.get("effect"), test.get("ci") or [None, None]
        if effect is None or None in ci:
            return f"time: {test['decision']}"
        return f"mean time x{effect:.2f} [{ci[0]:.2f}, {ci[1]:.2f}]"
    label = "Err" if kind == "error" else "Q"
    return f"{label} equal: {test['decision']}"


def p4_verdict(records: list) -> dict:
    """P.4: R*'s Err and Q equivalent to R's (TOST) and its mean planning time lower (bootstrap CI of the ratio)."""
    records = [r for r in records if r.get("schema") == "gmctl.evaluation/1"]
    found = evaluation_properties(records, {})["p4"]
    if found is None:
        return {"holds": None, "test": "no R* evaluation in the store (gmctl evolve --rstar)", "ours": "-",
                "paper": PAPER["p4"], "detail": None}
    by = {(r["object"]["name"], r["heuristic"]): r for r in records}
    parts = []
    for row in found["objects"]:
        plain, star = by.get((row["object"], "forest")), by.get((row["object"], "rstar"))
        if plain is None or star is None:
            continue
        if star["fallback"]:
            parts.append(f"{row['object']}: R* -> R (no data)")
            continue
        parts.append(f"{row['object']}: " + ", ".join(_p4_part(row["tests"].get(k), k) for k in ("time", "error", "quality")))
    return {"holds": found["holds"],
            "test": f"on every object R* covers: Err and Q equivalent to R's (TOST, +-"
                    f"{1000 * found.get('error_margin_m', 0.002):.0f} mm and +-{100 * found['quality_tolerance']:.0f}%) "
                    "and the bootstrap CI of the mean-time ratio R* / R below 1",
            "ours": "; ".join(parts), "paper": PAPER["p4"], "detail": found}


def _plans(trials: list) -> str:
    counts = [n for t in trials for n in t.get("plans", [])]
    return "-" if not counts else f"{sum(counts) / len(counts):.1f}"


def p5_verdict(trials: list) -> dict:
    """P.5: R*'s grasps hold in physics (Clopper-Pearson CI of the success share, lower end >= P5_MIN_SHARE)."""
    if not trials:
        return {"holds": None, "test": "no physics trials in the store (gmctl evolve --rstar)", "ours": "-",
                "paper": PAPER["p5"]}
    successes = sum(t["successes"] for t in trials)
    total = sum(t["grasps"] for t in trials)
    fell_back = [t["object"]["name"] for t in trials if t["fallback"]]
    interval = stats.binomtest(successes, total).proportion_ci(confidence_level=1 - ALPHA, method="exact")
    low, high = float(interval.low), float(interval.high)
    return {"holds": bool(low >= P5_MIN_SHARE),
            "test": f"the lower end of the {100 * (1 - ALPHA):.0f}% Clopper-Pearson interval of the share of trials "
                    f"that hold in the dynamics check (pulled by their weight in 6 directions) is at least "
                    f"{P5_MIN_SHARE:g}; a trial plans with R* until a grasp is valid, as the paper's robot did",
            "ours": f"{successes} of {total} trials held ({100 * successes / total:.0f}%, CI [{low:.2f}, {high:.2f}]), "
                    f"{_plans(trials)} plans per trial until a valid grasp"
                    + (f" (R* -> R on {', '.join(fell_back)})" if fell_back else ""),
            "paper": PAPER["p5"], "successes": successes, "trials": total, "ci": [low, high]}
