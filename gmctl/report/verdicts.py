"""Statistical verdicts on the paper's properties: tests that can fail (pure numpy / scipy).

A property is "shown" only when a stated test rejects its null hypothesis at level
:data:`ALPHA` and the effect is large enough to matter; "not shown" when the data are
there but do not support it; "not enough data" below the stated minimum number of points.
Every verdict is a :class:`Verdict` (test name, statistic, p-value, effect size with a
bootstrap confidence interval, n, decision and a one-line sentence).

The tests:

- **Trend that falls** (P.1 |S_n|, P.2 errors): Mann-Kendall, i.e. Kendall's tau of the values
  against the generation, one-sided (falling), exact for small n without ties; the effect is
  the ratio of the means of the last and first windows (each a quarter of the series rounded
  up, at most :data:`MAX_WINDOW` points) with a percentile bootstrap CI (windows resampled
  independently). Shown when p < alpha and the CI's upper end is below 1. From 3 points a
  verdict is made; a window needs 2 points for a CI, so "shown" needs at least 5. Generations are
  treated as exchangeable under the null; serial correlation of an evolving manifold makes
  the test somewhat liberal, which the effect-size condition guards against.
- **No rise after an introduction** (P.3): Mann-Whitney U, one-sided (after > before), on
  the per-grasp errors of an earlier object before and after a new object was introduced;
  the effect is the rise of the mean with a bootstrap CI. Shown when no significant rise is
  found and the CI's upper end is within the stated tolerance.
- **Equal performance** (P.4): two one-sided Welch t-tests (TOST) with a stated margin; shown
  when both reject (the difference lies within +- the margin). **Faster**: the ratio of mean
  times R* / R with a bootstrap CI, shown when the CI's upper end is below 1.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from scipy import stats

#: Significance level of every test.
ALPHA = 0.05
#: Fewest points (generations) a trend verdict is made on.
MIN_TREND_POINTS = 3
#: Fewest values per group for the two-sample verdicts (P.3, P.4).
MIN_GROUP = 2
#: Bootstrap resamples and the fixed seed of their stream (verdicts are deterministic).
BOOTSTRAP_RESAMPLES = 2000
BOOTSTRAP_SEED = 20160516
#: Largest window (points) at each end of a trend for the effect size.
MAX_WINDOW = 5

SHOWN, NOT_SHOWN, NOT_ENOUGH = "shown", "not shown", "not enough data"


@dataclass(frozen=True)
class Verdict:
    """The outcome of one statistical verdict.

    Attributes
    ----------
    test : str
        The test's name.
    statistic, p_value : float or None
    effect : float or None
        Effect size (its meaning is in ``effect_name``).
    effect_name : str
    ci : tuple of float or None
        ``(low, high)`` bootstrap confidence interval of ``effect`` at level 1 - alpha.
    n : int
        Points the verdict stands on.
    alpha : float
    decision : str
        ``"shown"``, ``"not shown"`` or ``"not enough data"``.
    sentence : str
        One line for people.
    """

    test: str
    statistic: float | None
    p_value: float | None
    effect: float | None
    effect_name: str
    ci: tuple | None
    n: int
    alpha: float
    decision: str
    sentence: str

    @property
    def holds(self) -> bool | None:
        """True when shown, False when not shown, None with too little data."""
        return None if self.decision == NOT_ENOUGH else self.decision == SHOWN

    def to_dict(self) -> dict:
        """JSON-ready (non-finite numbers become None)."""
        out = asdict(self)
        for key in ("statistic", "p_value", "effect"):
            out[key] = _finite(out[key])
        out["ci"] = None if self.ci is None else [_finite(c) for c in self.ci]
        return out


def _finite(value: Any) -> float | None:
    if value is None:
        return None
    value = float(value)
    return value if math.isfinite(value) else None


def _clean(values: Any) -> np.ndarray:
    values = np.asarray([np.nan if v is None else v for v in values], dtype=float)
    return values[np.isfinite(values)]


def _bootstrap_ci(first: np.ndarray, second: np.ndarray, effect: Callable, alpha: float) -> tuple[float, float]:
    """Percentile CI of ``effect(first, second)``, both samples resampled independently."""
    rng = np.random.default_rng(BOOTSTRAP_SEED)
    a = first[rng.integers(0, first.size, (BOOTSTRAP_RESAMPLES, first.size))]
    b = second[rng.integers(0, second.size, (BOOTSTRAP_RESAMPLES, second.size))]
    with np.errstate(divide="ignore", invalid="ignore"):
        values = effect(a, b)
    values = values[np.isfinite(values)]
    if values.size == 0:
        return (float("nan"), float("nan"))
    low, high = np.quantile(values, [alpha / 2, 1 - alpha / 2])
    return float(low), float(high)


def _ratio_of_means(a: Any, b: Any) -> float:
    """mean(b) / mean(a) along the last axis (a: first window, b: last window)."""
    return np.mean(b, axis=-1) / np.mean(a, axis=-1)


def _difference_of_means(a: Any, b: Any) -> float:
    return np.mean(b, axis=-1) - np.mean(a, axis=-1)


def trend_falls(values: Any, what: str = "the series", alpha: float = ALPHA,
                min_points: int = MIN_TREND_POINTS) -> Verdict:
    """Whether a series over generations falls: Mann-Kendall plus the last/first window ratio.

    Parameters
    ----------
    values : sequence of float, shape (n,)
        One value per generation, oldest first (None / NaN dropped).
    what : str
        Named in the sentence.
    alpha : float
    min_points : int

    Returns
    -------
    Verdict
        Effect: mean of the last window / mean of the first window (< 1: fell).
    """
    y = _clean(values)
    n = int(y.size)
    name = "Mann-Kendall (Kendall tau vs generation, one-sided: falls)"
    if n < min_points:
        return Verdict(name, None, None, None, "last/first window mean ratio", None, n, alpha, NOT_ENOUGH,
                       f"{what}: {n} points, at least {min_points} needed for a trend verdict")
    window = max(1, min(MAX_WINDOW, math.ceil(n / 4)))
    first, last = y[:window], y[-window:]
    ratio = float(np.mean(last) / np.mean(first)) if np.mean(first) != 0 else float("nan")
    # a window of one point has no spread to resample: no CI, so no "shown" below 5 points
    ci = _bootstrap_ci(first, last, _ratio_of_means, alpha) if window >= 2 else (float("nan"), float("nan"))
    if np.ptp(y) == 0:
        tau, p = 0.0, 1.0
    else:
        result = stats.kendalltau(np.arange(n), y, alternative="less")
        tau, p = float(result.statistic), float(result.pvalue)
    shown = p < alpha and math.isfinite(ci[1]) and ci[1] < 1.0
    decision = SHOWN if shown else NOT_SHOWN
    why = "" if shown else (" (no significant fall)" if p >= alpha else " (last window not clearly lower)")
    interval = f"[{ci[0]:.2f}, {ci[1]:.2f}]" if math.isfinite(ci[0]) else "(no CI: one-point windows)"
    sentence = (f"{what} falls: {decision}{why}; tau = {tau:+.2f}, p = {p:.3g} (alpha {alpha:g}), "
                f"last/first {window}-point mean {ratio:.2f} {interval}, n = {n}")
    return Verdict(name, tau, p, ratio, "last/first window mean ratio", ci, n, alpha, decision, sentence)


def no_rise(before: Any, after: Any, tolerance: float, what: str = "the error", alpha: float = ALPHA,
            min_group: int = MIN_GROUP) -> Verdict:
    """Whether values stay put after an event: no significant rise, and the rise's CI within tolerance.

    Parameters
    ----------
    before, after : sequence of float
        Per-grasp values before and after (e.g. an earlier object's epsilon in m).
    tolerance : float
        Largest rise of the mean (same unit) that counts as staying put.
    what : str
    alpha : float
    min_group : int

    Returns
    -------
    Verdict
        Effect: mean(after) - mean(before), with its bootstrap CI.
    """
    a, b = _clean(before), _clean(after)
    n = int(a.size + b.size)
    name = "Mann-Whitney U (one-sided: after > before) + bootstrap CI of the rise"
    if a.size < min_group or b.size < min_group:
        return Verdict(name, None, None, None, "rise of the mean", None, n, alpha, NOT_ENOUGH,
                       f"{what}: {a.size} values before and {b.size} after, at least {min_group} each needed")
    rise = float(b.mean() - a.mean())
    ci = _bootstrap_ci(a, b, _difference_of_means, alpha)
    if np.ptp(np.concatenate([a, b])) == 0:
        u, p = float(a.size * b.size / 2), 1.0
    else:
        result = stats.mannwhitneyu(b, a, alternative="greater")
        u, p = float(result.statistic), float(result.pvalue)
    shown = p >= alpha and ci[1] <= tolerance
    decision = SHOWN if shown else NOT_SHOWN
    why = "" if shown else (" (significant rise)" if p < alpha else " (a rise above the tolerance is not excluded)")
    sentence = (f"{what} does not rise: {decision}{why}; rise {rise:+.3g} [{ci[0]:+.3g}, {ci[1]:+.3g}] "
                f"(tolerance {tolerance:g}), p = {p:.3g} (alpha {alpha:g}), n = {a.size} + {b.size}")
    return Verdict(name, u, p, rise, "rise of the mean", ci, n, alpha, decision, sentence)


def equivalent(reference: Any, candidate: Any, margin: float, what: str = "the value", alpha: float = ALPHA,
               min_group: int = MIN_GROUP) -> Verdict:
    """Whether two samples' means are equal within +- ``margin``: TOST with Welch t-tests.

    Parameters
    ----------
    reference, candidate : sequence of float
    margin : float
        Equivalence margin (> 0, same unit as the values).

    Returns
    -------
    Verdict
        Effect: mean(candidate) - mean(reference), with its bootstrap CI; p is the larger of
        the two one-sided p-values.
    """
    a, b = _clean(reference), _clean(candidate)
    n = int(a.size + b.size)
    name = "TOST (two one-sided Welch t-tests)"
    if a.size < min_group or b.size < min_group:
        return Verdict(name, None, None, None, "difference of means", None, n, alpha, NOT_ENOUGH,
                       f"{what}: {a.size} and {b.size} values, at least {min_group} each needed")
    diff = float(b.mean() - a.mean())
    ci = _bootstrap_ci(a, b, _difference_of_means, alpha)
    se2 = a.var(ddof=1) / a.size + b.var(ddof=1) / b.size
    if se2 <= 0:
        t_stat, p = (float("inf"), 0.0) if abs(diff) < margin else (0.0, 1.0)
    else:
        se = math.sqrt(se2)
        # Welch-Satterthwaite degrees of freedom
        dof = se2 ** 2 / ((a.var(ddof=1) / a.size) ** 2 / (a.size - 1) + (b.var(ddof=1) / b.size) ** 2 / (b.size - 1))
        t_low, t_high = (diff + margin) / se, (diff - margin) / se
        p = float(max(stats.t.sf(t_low, dof), stats.t.cdf(t_high, dof)))
        t_stat = float(min(t_low, -t_high))
    shown = p < alpha
    decision = SHOWN if shown else NOT_SHOWN
    sentence = (f"{what} equal within +-{margin:g}: {decision}; difference {diff:+.3g} [{ci[0]:+.3g}, "
                f"{ci[1]:+.3g}], TOST p = {p:.3g} (alpha {alpha:g}), n = {a.size} + {b.size}")
    return Verdict(name, t_stat, p, diff, "difference of means", ci, n, alpha, decision, sentence)


def faster(reference_times: Any, candidate_times: Any, what: str = "the time", alpha: float = ALPHA,
           min_group: int = MIN_GROUP) -> Verdict:
    """Whether ``candidate`` takes less time than ``reference``: mean-time ratio with a bootstrap CI.

    Returns
    -------
    Verdict
        Effect: mean(candidate) / mean(reference); shown when the CI's upper end is below 1. The
        p-value is the one-sided Mann-Whitney U's (candidate < reference), for information.
    """
    a, b = _clean(reference_times), _clean(candidate_times)
    n = int(a.size + b.size)
    name = "bootstrap CI of the mean-time ratio (+ Mann-Whitney U, one-sided)"
    if a.size < min_group or b.size < min_group:
        return Verdict(name, None, None, None, "mean time ratio", None, n, alpha, NOT_ENOUGH,
                       f"{what}: {a.size} and {b.size} times, at least {min_group} each needed")
    ratio = float(b.mean() / a.mean()) if a.mean() > 0 else float("nan")
    ci = _bootstrap_ci(a, b, _ratio_of_means, alpha)
    if np.ptp(np.concatenate([a, b])) == 0:
        u, p = float(a.size * b.size / 2), 1.0
    else:
        result = stats.mannwhitneyu(b, a, alternative="less")
        u, p = float(result.statistic), float(result.pvalue)
    shown = math.isfinite(ci[1]) and ci[1] < 1.0
    decision = SHOWN if shown else NOT_SHOWN
    sentence = (f"{what} is lower: {decision}; ratio {ratio:.2f} [{ci[0]:.2f}, {ci[1]:.2f}], "
                f"p = {p:.3g} (alpha {alpha:g}), n = {a.size} + {b.size}")
    return Verdict(name, u, p, ratio, "mean time ratio", ci, n, alpha, decision, sentence)


def combine(verdicts: list) -> str:
    """The decision of several verdicts together: shown if all known are, not enough data if none is known."""
    decisions = [v.decision if isinstance(v, Verdict) else v for v in verdicts]
    known = [d for d in decisions if d != NOT_ENOUGH and d is not None]
    if not known:
        return NOT_ENOUGH
    return SHOWN if all(d == SHOWN for d in known) else NOT_SHOWN


def decision_holds(decision: str | None) -> bool | None:
    """The decision as the old ``holds`` field: True, False or None."""
    return None if decision in (None, NOT_ENOUGH) else decision == SHOWN
