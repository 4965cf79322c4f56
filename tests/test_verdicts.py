"""Tests of gmctl.report.verdicts: verdicts that can fail, and the P.1/P.2 verdicts of the report."""

from __future__ import annotations

import numpy as np
import pytest

from gmctl.report.metrics import properties
from gmctl.report.verdicts import ALPHA, NOT_ENOUGH, NOT_SHOWN, SHOWN, combine, equivalent, faster, no_rise, trend_falls
from gmctl.schemas import validate


def noisy_fall(n=40, seed=0):
    """|S_n|-like: 2000 falling to 100 over n generations, 25 % multiplicative noise."""
    rng = np.random.default_rng(seed)
    return 100 + 1900 * np.exp(-np.arange(n) / 10) * np.exp(0.25 * rng.standard_normal(n))


@pytest.mark.parametrize("series", [
    [5000.0] * 20,                                     # flat
    [3000.0, 1000.0] * 10,                             # zigzag
    list(np.linspace(100, 3000, 20)),                  # rising
    [9122, 2660, 8326],                                # the issue's 3-generation run
    [1, 9000, 2, 3],                                   # negative slope ... of one outlier
    [8000, 8000, 7999],                                # flat with a one-sample dip
    [240, 158, 320, 82, 125, 79],                      # saw-tooth of the issue's 6-generation run
])
def test_series_that_do_not_fall_give_no(series):
    verdict = trend_falls(series, "|S_n|")
    assert verdict.decision == NOT_SHOWN and verdict.holds is False
    assert verdict.n == len(series) and verdict.alpha == ALPHA
    assert "not shown" in verdict.sentence and "|S_n|" in verdict.sentence


def test_the_issue_series_had_negative_slopes_the_old_verdict_called_falls():
    """The least-squares slope of these is negative: the slope-sign verdict said 'yes'."""
    for series in ([9122, 2660, 8326], [1, 9000, 2, 3], [8000, 8000, 7999]):
        assert np.polyfit(np.arange(len(series)), series, 1)[0] < 0
        assert trend_falls(series).holds is False


def test_noisy_falling_series_gives_yes():
    for seed in range(5):
        verdict = trend_falls(noisy_fall(seed=seed), "|S_n|")
        assert verdict.decision == SHOWN and verdict.holds is True
        assert verdict.p_value < 1e-3 and verdict.statistic < 0
        low, high = verdict.ci
        assert low <= verdict.effect <= high < 0.3


def test_too_few_points_give_not_enough_data():
    for series in ([], [1200.0], [1200.0, 300.0], [None, 5.0, float("nan")]):
        verdict = trend_falls(series)
        assert verdict.decision == NOT_ENOUGH and verdict.holds is None
        assert verdict.p_value is None and "at least 3" in verdict.sentence


def test_a_short_perfect_fall_is_shown_only_when_the_test_can_reach_alpha():
    # exact Mann-Kendall: 3 points cannot go below p = 1/6, 5 points reach 1/120
    assert trend_falls([3, 2, 1]).decision == NOT_SHOWN
    five = trend_falls([5, 4, 3, 2, 1])
    assert five.decision == SHOWN and five.p_value == pytest.approx(1 / 120)


def test_a_significant_trend_with_a_tiny_effect_still_needs_the_window_ratio_below_one():
    # a steady fall of 0.01 % per generation: significant, but the last window is not clearly lower
    # once noise of 5 % is added; the CI of the window ratio straddles 1
    rng = np.random.default_rng(3)
    series = 1000 * (1 - 1e-4 * np.arange(30)) * (1 + 0.05 * rng.standard_normal(30))
    verdict = trend_falls(series)
    assert verdict.decision == NOT_SHOWN
    assert verdict.ci[0] < 1.0 < verdict.ci[1]


def test_no_rise_shown_refuted_and_open():
    rng = np.random.default_rng(2)
    before = 0.004 + 0.0005 * rng.standard_normal(30)
    same = 0.004 + 0.0005 * rng.standard_normal(30)
    risen = 0.006 + 0.0005 * rng.standard_normal(30)
    assert no_rise(before, same, 1e-3).decision == SHOWN
    up = no_rise(before, risen, 1e-3)
    assert up.decision == NOT_SHOWN and up.p_value < 1e-6 and up.effect == pytest.approx(0.002, abs=3e-4)
    # two noisy values each: no significant rise, but a rise above 1 mm is not excluded either
    wide = no_rise([0.002, 0.008], [0.003, 0.009], 1e-3)
    assert wide.decision == NOT_SHOWN and wide.p_value >= 0.05 and wide.ci[1] > 1e-3
    assert no_rise([0.004], [0.004, 0.005], 1e-3).decision == NOT_ENOUGH


def test_equivalence_and_speed():
    rng = np.random.default_rng(1)
    r = 0.30 + 0.05 * rng.standard_normal(100)
    assert equivalent(r, 0.30 + 0.05 * rng.standard_normal(100), 0.03).decision == SHOWN
    assert equivalent(r, 0.20 + 0.05 * rng.standard_normal(100), 0.03).decision == NOT_SHOWN
    assert equivalent(r[:5], r[5:10], 0.03).decision == NOT_SHOWN  # too noisy to show it
    times = 0.8 + 0.1 * rng.random(40)
    quick = faster(times, 0.25 * times[::-1])
    assert quick.decision == SHOWN and quick.ci[1] < 0.3
    assert faster(times, times[::-1]).decision == NOT_SHOWN
    assert faster([1.0], [0.1, 0.2]).decision == NOT_ENOUGH


def test_combine():
    assert combine([SHOWN, SHOWN]) == SHOWN
    assert combine([SHOWN, NOT_SHOWN]) == NOT_SHOWN
    assert combine([NOT_ENOUGH, NOT_ENOUGH]) == NOT_ENOUGH
    assert combine([]) == NOT_ENOUGH


def test_verdicts_are_deterministic_and_json_ready():
    a, b = trend_falls(noisy_fall()), trend_falls(noisy_fall())
    assert a == b
    record = a.to_dict()
    assert set(record) == {"test", "statistic", "p_value", "effect", "effect_name", "ci", "n", "alpha", "decision",
                           "sentence"}


def _rows(sizes, errors):
    return [{"generation": g, "samples": 1000, "experiences": 40 if g else 0, "new_samples": s,
             "components": 8 if g else 0, "holdout_error_m": e, "kdtree_holdout_error_m": 0.002,
             "fixed_holdout_error_m": e, "kdtree_fixed_holdout_error_m": 0.002}
            for g, (s, e) in enumerate(zip(sizes, errors, strict=True))]


def test_report_properties_use_the_tests():
    zig = properties(_rows([0, 9122, 2660, 8326], [0.01, 0.009, 0.011, 0.008]))
    assert zig["p1_new_samples_slope"] < 0 and zig["p1_holds"] is False
    assert zig["p1"]["decision"] == NOT_SHOWN and zig["components_sequence"] == [0, 8, 8, 8]
    sizes = np.r_[0, noisy_fall(30)].astype(int)
    errors = 0.004 + 0.006 * np.exp(-np.arange(31) / 8)
    falling = properties(_rows(sizes, errors))
    assert falling["p1_holds"] is True and falling["p2_holds"] is True
    assert falling["p1"]["n"] == 30 and falling["p2"]["n"] == 31
    validate(falling)
    validate(zig)
    assert properties([])["p1_holds"] is None
