"""Two-parameter weightings (``llo``, ``prelec2``) against mpmath references computed here.

The references are independent of cptmarl: the weighting formulas, written out in mpmath at 40
digits, and the rank-dependent CPT sum over the sorted distinct outcomes from its definition
(gains weighted from the best down, losses from the worst up). Tolerance: relative 1e-12 on the
weights, 1e-10 on values (float64 arithmetic in cptmarl).
"""

from __future__ import annotations

import math

import mpmath as mp
import pytest
import torch

from cptmarl.cpt import (
    CPTParams,
    certainty_equivalent,
    cpt_estimate,
    cpt_value,
    cpt_value_batched,
    llo_weight,
    prelec2_weight,
    stack_params,
    weight_gain,
    weight_loss,
)
from cptmarl.errors import UserError

mp.mp.dps = 40
F64 = torch.float64

#: (kind, gamma, delta, elevation_gain, elevation_loss): curvatures below and above 1,
#: elevations below and above 1 (Bruhin et al. 2010 report delta+ ~ 0.8-1, delta- ~ 1.1).
SETS = [
    ("llo", "0.45", "0.6", "0.8", "1.3"),
    ("llo", "1.4", "0.7", "1.6", "0.5"),
    ("prelec2", "0.55", "0.7", "0.9", "1.2"),
    ("prelec2", "1.3", "0.8", "0.6", "1.7"),
]
PROBS = ["1e-9", "0.001", "0.05", "0.25", "0.5", "0.75", "0.95", "0.999", "0.999999"]
LOTTERIES = [
    (["100", "-100"], ["0.5", "0.5"]),
    (["50", "20"], ["0.05", "0.95"]),
    (["-40", "-5", "0", "15", "80"], ["0.1", "0.2", "0.2", "0.3", "0.2"]),
    (["-150", "-50"], ["0.9", "0.1"]),
    (["5000", "0"], ["0.001", "0.999"]),
]


def mp_w(p: mp.mpf, kind: str, g: mp.mpf, e: mp.mpf) -> mp.mpf:
    if p <= 0:
        return mp.mpf(0)
    if p >= 1:
        return mp.mpf(1)
    if kind == "llo":
        return e * p**g / (e * p**g + (1 - p) ** g)
    return mp.exp(-e * (-mp.log(p)) ** g)


def mp_value(xs, ps, kind, alpha, beta, lam, g, d, eg, el) -> mp.mpf:
    """Rank-dependent CPT value from the definition (distinct outcomes, sorted)."""
    pairs = sorted(zip(map(mp.mpf, xs), map(mp.mpf, ps), strict=True))
    total = mp.mpf(0)
    for i, (x, _) in enumerate(pairs):
        if x >= 0:
            above = sum(q for _, q in pairs[i:])
            strictly = sum(q for _, q in pairs[i + 1 :])
            pi = mp_w(above, kind, g, eg) - mp_w(strictly, kind, g, eg)
            total += pi * x**alpha
        else:
            below = sum(q for _, q in pairs[: i + 1])
            strictly = sum(q for _, q in pairs[:i])
            pi = mp_w(below, kind, d, el) - mp_w(strictly, kind, d, el)
            total += pi * (-lam * (-x) ** beta)
    return total


def params_of(s, alpha=0.88, beta=0.92, lam=2.25) -> CPTParams:
    kind, g, d, eg, el = s
    return CPTParams(
        alpha,
        beta,
        lam,
        float(g),
        float(d),
        weighting=kind,
        elevation_gain=float(eg),
        elevation_loss=float(el),
    )


@pytest.mark.parametrize("s", SETS, ids=lambda s: "-".join(s))
def test_weights_match_mpmath(s):
    kind, g, d, eg, el = s
    p = params_of(s)
    probs = torch.tensor([float(x) for x in PROBS], dtype=F64)
    wg, wl = weight_gain(probs, p), weight_loss(probs, p)
    for j, text in enumerate(PROBS):
        ref_g = mp_w(mp.mpf(text), kind, mp.mpf(g), mp.mpf(eg))
        ref_l = mp_w(mp.mpf(text), kind, mp.mpf(d), mp.mpf(el))
        assert float(wg[j]) == pytest.approx(float(ref_g), rel=1e-12, abs=1e-300)
        assert float(wl[j]) == pytest.approx(float(ref_l), rel=1e-12, abs=1e-300)
    edge = torch.tensor([-0.1, 0.0, 1.0, 1.5], dtype=F64)
    assert weight_gain(edge, p).tolist() == [0.0, 0.0, 1.0, 1.0]


@pytest.mark.parametrize("s", SETS, ids=lambda s: "-".join(s))
@pytest.mark.parametrize("lot", range(len(LOTTERIES)))
def test_exact_value_and_ce_match_mpmath(s, lot):
    xs, ps = LOTTERIES[lot]
    kind, g, d, eg, el = s
    p = params_of(s)
    ref = mp_value(
        xs, ps, kind, mp.mpf("0.88"), mp.mpf("0.92"), mp.mpf("2.25"), *map(mp.mpf, s[1:])
    )
    v = cpt_value([float(x) for x in xs], [float(q) for q in ps], p)
    assert v == pytest.approx(float(ref), rel=1e-10, abs=1e-12)
    ce = certainty_equivalent([float(x) for x in xs], [float(q) for q in ps], p)
    ref_ce = (
        ref ** (1 / mp.mpf("0.88"))
        if ref >= 0
        else -((-ref / mp.mpf("2.25")) ** (1 / mp.mpf("0.92")))
    )
    assert ce == pytest.approx(float(ref_ce), rel=1e-9, abs=1e-9)


def test_one_parameter_special_cases():
    """llo with elevation 1 is not TK92 but prelec2 with elevation 1 is Prelec's one-parameter
    form, and both are the identity at curvature 1 and elevation 1."""
    probs = torch.linspace(0, 1, 101, dtype=F64)
    one = CPTParams(1.0, 1.0, 1.0, 0.65, 0.65, weighting="prelec")
    two = CPTParams(1.0, 1.0, 1.0, 0.65, 0.65, weighting="prelec2")
    assert torch.allclose(weight_gain(probs, one), weight_gain(probs, two), rtol=0, atol=1e-15)
    for kind in ("llo", "prelec2"):
        flat = CPTParams(1.0, 1.0, 1.0, 1.0, 1.0, weighting=kind)
        assert torch.allclose(weight_gain(probs, flat), probs, atol=1e-15)


@pytest.mark.parametrize("s", SETS, ids=lambda s: "-".join(s))
def test_estimator_equals_exact_value_of_empirical_lottery(s):
    """The batch estimator on n samples is the exact value of the empirical lottery (each
    sample probability 1/n), with scalar and with stacked (tensor) parameters."""
    gen = torch.Generator().manual_seed(3)
    samples = torch.randn(3, 40, generator=gen, dtype=F64) * 30
    p = params_of(s)
    est = cpt_estimate(samples, p)
    exact = [cpt_value(row.tolist(), [1 / 40] * 40, p) for row in samples]
    assert est.tolist() == pytest.approx(exact, rel=1e-10, abs=1e-10)
    others = [params_of(SETS[0]), p, params_of(SETS[1])] if s[0] == "llo" else [p, p, p]
    stacked = stack_params(others, dtype=F64)
    assert isinstance(stacked.elevation_gain, torch.Tensor)
    est_stacked = cpt_estimate(samples, stacked)
    exact_each = [
        cpt_value(r.tolist(), [1 / 40] * 40, q) for r, q in zip(samples, others, strict=True)
    ]
    assert est_stacked.tolist() == pytest.approx(exact_each, rel=1e-10, abs=1e-10)
    batched = cpt_value_batched(samples, torch.full_like(samples, 1 / 40), stacked)
    assert batched.tolist() == pytest.approx(exact_each, rel=1e-10, abs=1e-10)


def test_gradients_are_finite_in_every_parameter():
    e_g = torch.tensor(0.8, dtype=F64, requires_grad=True)
    g = torch.tensor(0.5, dtype=F64, requires_grad=True)
    probs = torch.tensor([0.0, 1e-12, 0.3, 1 - 1e-12, 1.0], dtype=F64)
    for fn in (llo_weight, prelec2_weight):
        w = fn(probs, g, e_g).sum()
        dg, de = torch.autograd.grad(w, (g, e_g))
        assert math.isfinite(float(dg)) and math.isfinite(float(de))
        probs_inside = torch.tensor([0.2, 0.7], dtype=F64)
        assert torch.autograd.gradcheck(lambda a, b, f=fn, q=probs_inside: f(q, a, b), (g, e_g))


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(weighting="llo", gamma=0.0), "gamma must be finite and > 0, got 0.0"),
        (dict(weighting="prelec2", delta=-1.0), "delta must be finite and > 0, got -1.0"),
        (dict(weighting="llo", elevation_gain=0.0), "elevation_gain must be finite and > 0"),
        (dict(weighting="prelec2", elevation_loss=math.inf), "elevation_loss must be finite"),
        (dict(weighting="tk", elevation_gain=0.8), "elevation_gain applies to weighting llo"),
        (dict(weighting="prelec", elevation_loss=2.0), "elevation_loss applies to weighting llo"),
    ],
)
def test_validation_is_one_line(kwargs, message):
    base = dict(alpha=0.9, beta=0.9, lam=1.5, gamma=0.6, delta=0.7)
    with pytest.raises(UserError, match=message) as info:
        CPTParams(**{**base, **kwargs})
    assert "\n" not in str(info.value)


def test_from_dict_reference_format_reads_elevation():
    p = CPTParams.from_dict(
        {
            "alpha": 1.0,
            "beta": 1.0,
            "lambda": 1.0,
            "w_plus": {"kind": "llo", "gamma": 0.5, "elevation": 0.8},
            "w_minus": {"kind": "llo", "gamma": 0.6, "elevation": 1.2},
        }
    )
    assert (p.gamma, p.delta, p.elevation_gain, p.elevation_loss) == (0.5, 0.6, 0.8, 1.2)
    assert CPTParams.from_dict(p.to_dict()) == p


def test_agent_profiles_take_and_record_elevations():
    from cptmarl.agents.risk import build_profiles
    from cptmarl.training.agent_profiles import describe, parse_agent

    entry = dict(alpha=0.9, beta=0.9, lam=1.0, gamma=0.5, delta=0.6, weighting="llo")
    r = parse_agent({**entry, "elevation_gain": 0.7, "elevation_loss": 1.4}, "agents[0]")
    assert (r.params.elevation_gain, r.params.elevation_loss) == (0.7, 1.4)
    neutral = parse_agent("neutral", "agents[1]")
    profiles = build_profiles([r, neutral], 2, torch.zeros(2, 2))
    assert profiles.params.elevation_gain.shape == (2, 2, 1)
    assert profiles.params.elevation_gain[0, :, 0].tolist() == pytest.approx([0.7, 1.0])
    record = describe([r], ["bidder_0"], [1], [1])[0]["params"]
    assert record["elevation_gain"] == 0.7 and record["weighting"] == "llo"
    with pytest.raises(UserError, match="elevation_gain applies to weighting llo"):
        parse_agent({**entry, "weighting": "tk", "elevation_gain": 0.7}, "agents[0]")


def test_theory_best_response_with_llo():
    """The auction theory takes an llo bidder: its best response is the bid that maximises the
    exact CPT value on a fine grid (checked here by brute force)."""
    from cptmarl.theory.auction import best_response, bid_cpt_value

    p = CPTParams(0.8, 0.8, 1.0, 0.6, 0.6, weighting="llo", elevation_gain=0.7)
    br = best_response([60.0], p, n_opponents=2, opponent_slope=0.5)
    grid = torch.linspace(0, 60, 60001, dtype=F64)
    values = bid_cpt_value(torch.tensor(60.0, dtype=F64), grid, p, 2, 0.5)
    assert float(br.bid[0]) == pytest.approx(float(grid[values.argmax()]), abs=2e-3)
