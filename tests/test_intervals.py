"""Intervals of the benchmark's summaries: Wilson for 0/1 rates, bootstrap for the rest."""

import pytest
from scipy.stats import binomtest

from benchmarks.intervals import binary_summary, bootstrap_summary, wilson_interval


@pytest.mark.parametrize("k, n", [(0, 50), (1, 50), (50, 50), (3, 100), (7, 13), (0, 1)])
def test_wilson_matches_scipy(k, n):
    ci = binomtest(k, n).proportion_ci(method="wilson")
    assert wilson_interval(k, n) == pytest.approx((ci.low, ci.high), abs=1e-12)


def test_no_collision_in_50_episodes_is_not_a_zero_width_interval():
    summary = binary_summary([0.0] * 50)
    assert summary["mean"] == 0.0 and summary["interval"] == "wilson"
    assert summary["ci95"][0] == 0.0
    assert summary["ci95"][1] == pytest.approx(0.0713, abs=5e-4)


def test_binary_summary_refuses_a_rate_that_is_not_0_or_1():
    with pytest.raises(ValueError, match="0 or 1"):
        binary_summary([0.0, 0.5, 1.0])
    assert binary_summary([None, float("nan")]) is None


def test_bootstrap_is_seeded_and_labelled():
    values = [0.1, 0.4, 0.35, 0.8, 0.2]
    a, b = bootstrap_summary(values, 3, 500), bootstrap_summary(values, 3, 500)
    assert a == b and a["interval"] == "bootstrap"
    assert a["ci95"][0] <= a["mean"] <= a["ci95"][1]
    with pytest.raises(ValueError, match="n > 0"):
        wilson_interval(0, 0)
