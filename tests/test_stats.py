"""Statistics of the reproduction: bootstrap CIs, bands, curve statistics, verdict rules."""

import numpy as np
import pytest

from cptmarl.reproduction import stats
from cptmarl.reproduction.stats import Estimate


def test_bootstrap_ci_brackets_mean_and_is_deterministic():
    x = np.random.default_rng(0).normal(3.0, 1.0, size=50)
    a = stats.bootstrap(x)
    b = stats.bootstrap(x)
    assert a == b
    assert a.lo < a.value < a.hi
    assert a.value == pytest.approx(x.mean())
    # normal-theory CI of the mean for comparison: +-1.96 s/sqrt(n)
    half = 1.96 * x.std(ddof=1) / np.sqrt(x.size)
    assert (a.hi - a.lo) / 2 == pytest.approx(half, rel=0.2)


def test_bootstrap_ci_covers_true_mean_about_95_percent():
    rng = np.random.default_rng(1)
    hits = 0
    for k in range(200):
        x = rng.normal(0.0, 1.0, size=30)
        e = stats.bootstrap(x, n_boot=400, seed=k)
        hits += e.lo <= 0.0 <= e.hi
    assert 0.88 <= hits / 200 <= 0.99


def test_bootstrap_constant_and_empty():
    e = stats.bootstrap([2.0, 2.0, 2.0])
    assert (e.value, e.lo, e.hi) == (2.0, 2.0, 2.0)
    e = stats.bootstrap([np.nan, np.nan])
    assert np.isnan(e.value) and e.n == (0,)


def test_bootstrap_two_sample_ratio_and_difference():
    a = np.array([4.0, 4.2, 3.8, 4.1, 3.9])
    b = np.array([2.0, 2.1, 1.9, 2.05, 1.95])
    r = stats.bootstrap_two(a, b, stats.ratio_of_means)
    assert r.value == pytest.approx(2.0, rel=1e-3)
    assert 1.8 < r.lo < 2.0 < r.hi < 2.2
    d = stats.bootstrap_two(a, b, stats.diff_of_means)
    assert d.value == pytest.approx(2.0, rel=1e-3)
    assert d.lo > 1.5


def test_band_shapes_nan_and_single_seed():
    m = np.array([[1.0, 2.0, np.nan], [3.0, 4.0, 5.0]])
    mean, lo, hi = stats.band(m)
    assert mean.tolist() == [2.0, 3.0, 5.0]
    assert np.all(lo <= mean) and np.all(mean <= hi)
    assert lo[2] == hi[2] == 5.0
    mean, lo, hi = stats.band(np.array([[1.0, 2.0]]))
    assert mean.tolist() == lo.tolist() == hi.tolist() == [1.0, 2.0]


def test_windows():
    assert stats.early_slice(100) == slice(0, 25)
    assert stats.late_slice(100) == slice(75, 100)
    assert stats.final_slice(100) == slice(90, 100)
    assert stats.second_half_slice(7) == slice(3, 7)
    assert stats.final_slice(3) == slice(2, 3)
    assert stats.early_slice(1) == slice(0, 1)


def test_second_half_std_known_value():
    curve = np.r_[np.zeros(10), np.tile([1.0, -1.0], 5)]
    assert stats.second_half_std(curve) == pytest.approx(1.0)
    assert stats.second_half_var(curve) == pytest.approx(1.0)


def test_settling_of_saturating_curve_is_early():
    t = np.arange(100)
    curve = 1.0 - np.exp(-t / 5.0)
    s = stats.settling_iteration(curve)
    assert 5 < s < 40
    assert stats.converges(curve)


def test_slower_curve_settles_later():
    t = np.arange(100)
    fast = stats.settling_iteration(1.0 - np.exp(-t / 5.0))
    slow = stats.settling_iteration(1.0 - np.exp(-t / 20.0))
    assert slow > fast


def test_ramp_and_random_walk_do_not_converge():
    assert not stats.converges(np.arange(100.0))
    walk = np.cumsum(np.random.default_rng(3).normal(size=200))
    assert not stats.converges(walk)


def test_flat_curve_settles_at_zero_and_nan_is_filled():
    assert stats.settling_iteration(np.ones(20)) == 0
    curve = np.array([np.nan, 1.0, np.nan, 1.0, 1.0])
    assert stats.settling_iteration(curve) == 0


def _est(lo, hi):
    return Estimate((lo + hi) / 2, lo, hi)


@pytest.mark.parametrize(
    ("lo", "hi", "expected"),
    [(1.1, 2.0, "reproduced"), (0.5, 1.0, "not reproduced"), (0.9, 1.2, "inconclusive")],
)
def test_greater_than(lo, hi, expected):
    assert stats.greater_than(_est(lo, hi), 1.0) == expected


@pytest.mark.parametrize(
    ("lo", "hi", "expected"),
    [(-2.0, -0.1, "reproduced"), (0.0, 1.0, "not reproduced"), (-0.5, 0.5, "inconclusive")],
)
def test_less_than(lo, hi, expected):
    assert stats.less_than(_est(lo, hi), 0.0) == expected


@pytest.mark.parametrize(
    ("lo", "hi", "expected"),
    [
        (-0.1, 0.2, "reproduced"),
        (0.4, 0.9, "not reproduced"),
        (-0.9, -0.3, "not reproduced"),
        (-0.1, 0.5, "inconclusive"),
    ],
)
def test_within(lo, hi, expected):
    assert stats.within(_est(lo, hi), 0.3) == expected


def test_not_below_and_nan_and_combine():
    assert stats.not_below(_est(-0.2, 0.1), 0.3) == "reproduced"
    assert stats.not_below(_est(-0.9, -0.4), 0.3) == "not reproduced"
    assert stats.greater_than(Estimate(np.nan, np.nan, np.nan), 0.0) == "inconclusive"
    assert stats.combine(["reproduced", "reproduced"]) == "reproduced"
    assert stats.combine(["reproduced", "inconclusive"]) == "inconclusive"
    assert stats.combine(["inconclusive", "not reproduced"]) == "not reproduced"


def test_read_metrics_roundtrip(tmp_path):
    p = tmp_path / "metrics.csv"
    p.write_text("iteration,seed,reward/mean\n0,0,1\n1,0,2\n0,1,3\n1,1,\n")
    seeds, iters, cols = stats.read_metrics(p)
    assert seeds == [0, 1] and iters.tolist() == [0, 1]
    np.testing.assert_array_equal(cols["reward/mean"], [[1, 2], [3, np.nan]])
