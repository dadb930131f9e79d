"""cptmarl.theory.auction against values derived independently in this file.

Independent derivations (no cptmarl code on the expected side): the two-outcome CPT value
written from the definition in numpy, maximised by brute force over a very fine bid grid; the
equilibrium ODE b' = (v - b)/alpha * d/dv ln w+(G(v)) integrated with RK4 (analytic derivative
of the TK weight); closed forms for risk-neutral and CRRA bidders.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from cptmarl.cpt import CPTParams
from cptmarl.errors import UserError
from cptmarl.theory import (
    bayes_nash_bid,
    best_response,
    bid_cpt_value,
    symmetric_equilibrium,
    win_probability,
)

TK92 = CPTParams.tk92()
V_MAX = 100.0


# ---------------------------------------------------------------- independent formulas (numpy)
def tk_w(p, g):
    p = np.clip(np.asarray(p, dtype=np.float64), 0.0, 1.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        w = p**g / (p**g + (1 - p) ** g) ** (1 / g)
    return np.where(p <= 0, 0.0, np.where(p >= 1, 1.0, w))


def u(x, a=0.88, b=0.88, lam=2.25):
    x = np.asarray(x, dtype=np.float64)
    return np.where(x >= 0, np.abs(x) ** a, -lam * np.abs(x) ** b)


def two_outcome_cpt(hi, p_hi, lo, g=0.61, d=0.69, a=0.88, b=0.88, lam=2.25):
    """CPT of {hi: p_hi, lo: 1 - p_hi} (hi >= lo, already relative to the reference point),
    from the rank-dependent definition: gains weighted from the best down, losses from the
    worst up."""
    both_gain = (hi >= 0) & (lo >= 0)
    both_loss = (hi < 0) & (lo < 0)
    uh, ul = u(hi, a, b, lam), u(lo, a, b, lam)
    mixed = tk_w(p_hi, g) * uh + tk_w(1 - p_hi, d) * ul
    gains = tk_w(p_hi, g) * uh + (1 - tk_w(p_hi, g)) * ul
    losses = (1 - tk_w(1 - p_hi, d)) * uh + tk_w(1 - p_hi, d) * ul
    return np.where(both_gain, gains, np.where(both_loss, losses, mixed))


def brute_force_br(v, n_opp, slope, ref=0.0, points=400_001):
    """Argmax and max of the bid's CPT value over a uniform grid on [0, min(v, slope*v_max)]."""
    hi = min(v, slope * V_MAX)
    b = np.linspace(0.0, hi, points)
    f = np.minimum(1.0, b / (slope * V_MAX)) ** n_opp
    c = two_outcome_cpt(v - b - ref, f, np.full_like(b, -ref))
    k = int(np.argmax(c))
    return b[k], c[k], hi / (points - 1)


def cpt_of_bid(v, b, n_opp, slope, ref=0.0):
    f = min(1.0, b / (slope * V_MAX)) ** n_opp
    return float(two_outcome_cpt(np.array(v - b - ref), np.array(f), np.array(-ref)))


# ------------------------------------------------------------------------------- best response
CASES = [
    # (n_opponents, slope, ref, values)
    (1, 0.5, 0.0, [5.0, 10.0, 25.0, 40.0, 55.0, 60.0, 64.0, 67.0, 80.0, 99.0]),
    (5, 5 / 6, 0.0, [30.0, 65.0, 75.0, 85.0, 90.0, 93.0]),
    (1, 0.5, 10.0, [5.0, 15.0, 20.0, 30.0, 40.0, 50.0, 60.0, 62.0, 75.0]),
    (2, 0.6, -5.0, [10.0, 45.0, 70.0]),
]


@pytest.mark.parametrize(("n_opp", "slope", "ref", "values"), CASES)
def test_best_response_matches_brute_force(n_opp, slope, ref, values):
    params = TK92.replace(ref=ref)
    br = best_response(values, params, n_opp, slope, V_MAX)
    for v, bid, val in zip(values, br.bid.tolist(), br.cpt_value.tolist(), strict=True):
        b_grid, c_grid, step = brute_force_br(v, n_opp, slope, ref)
        c_ours = cpt_of_bid(v, bid, n_opp, slope, ref)
        # ours is the global maximum (at least as good as the finest grid), and it is its value
        assert c_ours >= c_grid - 1e-9 * max(1.0, abs(c_grid)), (v, bid, b_grid)
        assert math.isclose(val, c_ours, rel_tol=1e-9, abs_tol=1e-9)
        assert abs(bid - b_grid) <= 2 * step + 1e-6, (v, bid, b_grid)


def test_best_response_reproduces_the_issue_numbers():
    """Issue 12's TK92 numbers (rounded as the issue states them)."""
    v = torch.linspace(10, 60, 101, dtype=torch.float64)
    gap = v / 2 - best_response(v, TK92, 1, 0.5).bid
    assert 1.35 <= float(gap.min()) <= 1.45 and 6.05 <= float(gap.max()) <= 6.15
    assert abs(float(best_response(40.0, TK92, 1, 0.5).bid) - 14.5) < 0.05
    # the jump to the sure win b = 50 (the issue says near 66; it happens at v = 65.0)
    v = torch.linspace(64.0, 66.0, 201, dtype=torch.float64)
    bids = best_response(v, TK92, 1, 0.5).bid
    jump = float(v[bids >= 50.0 - 1e-9].min())
    assert 64.9 < jump < 65.1 and bool((bids[v < jump] < 30).all())
    v = torch.linspace(65, 90, 51, dtype=torch.float64)
    gap = 5 * v / 6 - best_response(v, TK92, 5, 5 / 6).bid
    assert float(gap.min()) >= 5.9 and float(gap.max()) <= 8.4  # the issue: "6-8 units"
    ref10 = TK92.replace(ref=10.0)
    assert abs(float(best_response(40.0, ref10, 1, 0.5).bid) - 22.7) < 0.05
    assert abs(float(best_response(60.0, ref10, 1, 0.5).bid) - 38.1) < 0.05
    v = torch.linspace(30, 60, 61, dtype=torch.float64)
    assert bool((best_response(v, ref10, 1, 0.5).bid > v / 2).all())


@pytest.mark.parametrize("n_opp", [1, 2, 5])
def test_neutral_best_response_to_bayes_nash_is_bayes_nash(n_opp):
    """Identity CPT params vs BNE opponents: the best response is the BNE bid itself."""
    v = torch.linspace(0, 100, 41, dtype=torch.float64)
    br = best_response(v, CPTParams.risk_neutral(), n_opp)  # default slope: n / (n + 1)
    assert torch.allclose(br.bid, bayes_nash_bid(v, n_opp + 1), atol=1e-7, rtol=0)
    assert torch.allclose(br.win_prob, (v / V_MAX) ** n_opp, atol=1e-7, rtol=0)


@pytest.mark.parametrize("r", [0.5, 0.88])
def test_crra_best_response(r):
    """u = x^r, identity weighting, vs n BNE opponents: argmax (v-b)^r b^n = n v / (n + r)."""
    n = 3
    v = torch.tensor([20.0, 50.0, 70.0], dtype=torch.float64)
    params = CPTParams(r, r, 1.0, weighting="identity")
    br = best_response(v, params, n, 0.9)  # cap 90 is above every n v / (n + r) here
    assert torch.allclose(br.bid, n * v / (n + r), atol=1e-7, rtol=0)


def test_best_response_under_inference_mode_and_no_grad():
    want = best_response([40.0], TK92).bid
    with torch.inference_mode():
        assert torch.equal(best_response(torch.tensor([40.0]), TK92).bid, want)
    with torch.no_grad():
        assert torch.equal(best_response([40.0], TK92).bid, want)
    assert not want.requires_grad


def test_bid_cpt_value_and_win_probability():
    assert float(win_probability(25.0, 1, 0.5)) == 0.5
    assert float(win_probability(60.0, 3, 0.5)) == 1.0
    c = bid_cpt_value(torch.tensor([40.0]), torch.tensor([15.0]), TK92.replace(ref=10.0), 1, 0.5)
    assert math.isclose(float(c), cpt_of_bid(40.0, 15.0, 1, 0.5, 10.0), rel_tol=1e-12)


# ------------------------------------------------------------------------ symmetric equilibrium
def dlogw_dv(v, n, g=0.61):
    """d/dv ln w+(G(v)) for TK: (gamma/p - (p^(g-1) - (1-p)^(g-1)) / (p^g + (1-p)^g)) dp/dv."""
    p = (v / V_MAX) ** (n - 1)
    dp = (n - 1) * v ** (n - 2) / V_MAX ** (n - 1)
    return (g / p - (p ** (g - 1) - (1 - p) ** (g - 1)) / (p**g + (1 - p) ** g)) * dp


def ode_equilibrium(v_end, n, alpha=0.88, g=0.61, v0=1e-6, h=2e-3):
    """RK4 in x = ln v from v0, where b = v0 c/(alpha + c), c = (N-1) gamma (small-v limit)."""
    c = (n - 1) * g
    b = v0 * c / (alpha + c)
    x, x_end = math.log(v0), math.log(v_end)
    steps = math.ceil((x_end - x) / h)
    h = (x_end - x) / steps

    def f(x, b):
        v = math.exp(x)
        return v * (v - b) / alpha * dlogw_dv(v, n, g)

    for _ in range(steps):
        k1 = f(x, b)
        k2 = f(x + h / 2, b + h / 2 * k1)
        k3 = f(x + h / 2, b + h / 2 * k2)
        k4 = f(x + h, b + h * k3)
        b += h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        x += h
    return b


@pytest.mark.parametrize("n", [2, 3])
def test_symmetric_equilibrium_solves_the_ode(n):
    values = [10.0, 40.0, 75.0, 95.0]
    ours = symmetric_equilibrium(values, TK92, n, V_MAX).tolist()
    for v, b in zip(values, ours, strict=True):
        assert math.isclose(b, ode_equilibrium(v, n), rel_tol=1e-7), (v, b)


def test_symmetric_equilibrium_issue_numbers():
    """Issue 12: two TK92 bidders shade 3-7 units below v/2 over most of [10, 90]."""
    v = torch.linspace(10, 90, 801, dtype=torch.float64)
    gap = v / 2 - symmetric_equilibrium(v, TK92, 2)
    inside = (gap >= 3) & (gap <= 7)
    assert float(inside.double().mean()) > 0.8 and float(gap.max()) < 7


@pytest.mark.parametrize("n", [2, 3, 6])
def test_symmetric_equilibrium_neutral_and_crra_limits(n):
    v = torch.linspace(0, 100, 21, dtype=torch.float64)
    neutral = symmetric_equilibrium(v, CPTParams.risk_neutral(), n)
    assert torch.allclose(neutral, (n - 1) * v / n, atol=1e-10, rtol=0)
    r = 0.6
    crra = symmetric_equilibrium(v, CPTParams(r, r, 1.0, weighting="identity"), n)
    assert torch.allclose(crra, (n - 1) * v / (n - 1 + r), atol=1e-10, rtol=0)


def test_errors():
    with pytest.raises(UserError, match="reference point 0"):
        symmetric_equilibrium([10.0], TK92.replace(ref=5.0))
    with pytest.raises(UserError, match="values must lie in"):
        best_response([120.0], TK92)
    with pytest.raises(UserError, match="n_opponents"):
        best_response([10.0], TK92, 0)
    with pytest.raises(UserError, match="opponent_slope"):
        best_response([10.0], TK92, 1, -0.5)
    with pytest.raises(UserError, match="n_bidders"):
        bayes_nash_bid([10.0], 1)
    with pytest.raises(UserError, match="v_max"):
        best_response([10.0], TK92, v_max=float("nan"))


def test_docs_table_is_what_the_code_prints():
    """docs/theory.md: the snippet prints exactly the documented table."""
    import contextlib
    import io
    import re
    from pathlib import Path

    text = (Path(__file__).resolve().parents[1] / "docs" / "theory.md").read_text()
    match = next(re.finditer(r"```python\n(.*?)```\n", text, re.S))
    lines, started = [], False
    for line in text[match.end() :].splitlines()[1:]:
        if line.startswith("    "):
            started = True
            lines.append(line[4:])
        elif started:
            break
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        exec(compile(match[1], "docs/theory.md", "exec"), {})  # noqa: S102
    assert out.getvalue().rstrip("\n").splitlines() == [line.rstrip() for line in lines]
    assert len(lines) == 10
