"""Property-based tests of cptmarl.cpt (hypothesis; small example counts to stay fast)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from cptmarl.cpt import (
    TK_MIN_GAMMA,
    CPTParams,
    certainty_equivalent,
    cpt_estimate,
    cpt_estimate_parts,
    cpt_value,
    decision_weights,
    stack_params,
    utility,
    weight_gain,
    weight_loss,
)

REF = json.loads((Path(__file__).parent / "data" / "cpt_reference_values.json").read_text())
PWL_L = next(p for p in REF["parameter_sets"] if p["w_plus"]["kind"] == "pwl")["w_plus"]["L"]
F64 = torch.float64
FAST = settings(max_examples=40, deadline=None)


def close(a: float, b: float, rel: float = 1e-9) -> bool:
    return abs(a - b) <= rel * max(1.0, abs(b))


@st.composite
def cpt_params(draw, kinds=("tk", "prelec", "identity", "pwl")):
    kind = draw(st.sampled_from(kinds))
    alpha = draw(st.floats(0.2, 1.5))
    beta = draw(st.floats(0.2, 1.5))
    lam = draw(st.floats(0.3, 3.0))
    if kind == "tk":
        g, d = draw(st.floats(TK_MIN_GAMMA, 1.5)), draw(st.floats(TK_MIN_GAMMA, 1.5))
    elif kind == "prelec":
        g, d = draw(st.floats(0.2, 1.5)), draw(st.floats(0.2, 1.5))
    else:
        g = d = 1.0
    pwl = PWL_L if kind == "pwl" else None
    return CPTParams(alpha, beta, lam, g, d, weighting=kind, pwl_gain=pwl, pwl_loss=pwl)


# Real-valued samples mixed with small integers, so ties and exact zeros are common.
sample_value = st.one_of(st.floats(-100.0, 100.0, allow_nan=False), st.integers(-3, 3).map(float))
sample_lists = st.lists(sample_value, min_size=1, max_size=40)


def t64(xs) -> torch.Tensor:
    return torch.tensor(xs, dtype=F64)


@FAST
@given(sample_lists)
def test_identity_params_give_the_mean(xs):
    x = t64(xs)
    assert close(float(cpt_estimate(x, CPTParams.risk_neutral())), float(x.mean()))


@FAST
@given(
    st.lists(st.tuples(sample_value, st.floats(0.01, 1.0)), min_size=1, max_size=12),
)
def test_identity_lottery_value_is_expected_value(pairs):
    xs = [x for x, _ in pairs]
    total = sum(w for _, w in pairs)
    ps = [w / total for _, w in pairs]
    ev = sum(x * p for x, p in zip(xs, ps, strict=True))
    assert abs(cpt_value(xs, ps, CPTParams.risk_neutral()) - ev) <= 1e-9 * max(1.0, abs(ev))


@FAST
@given(cpt_params(), st.lists(st.floats(0.0, 1.0), min_size=1, max_size=30))
def test_weights_pin_ends_and_increase(params, ps):
    grid = torch.sort(t64(ps + [0.0, 1.0])).values
    for fn in (weight_gain, weight_loss):
        w = fn(grid, params)
        assert float(w[0]) == 0.0 and float(w[-1]) == 1.0
        tol = 1e-6 if params.weighting == "pwl" else 1e-12  # pwl fits are rounded at knots
        assert bool((w[1:] - w[:-1] >= -tol).all())
        assert bool(((w >= 0) & (w <= 1)).all())


@FAST
@given(cpt_params(), sample_value)
def test_sure_outcome_gives_utility(params, x):
    u = float(utility(t64(x), params))
    assert close(cpt_value([x], [1.0], params), u)
    assert close(float(cpt_estimate(t64([x] * 7), params)), u)
    assert close(certainty_equivalent([x], [1.0], params), x, rel=1e-7)


@FAST
@given(cpt_params(), sample_lists)
def test_estimator_equals_exact_value_of_empirical_lottery(params, xs):
    n = len(xs)
    exact = cpt_value(xs, [1.0 / n] * n, params)
    parts = cpt_estimate_parts(t64(xs), params)
    assert close(float(parts.value), exact)
    dw = decision_weights(xs, [1.0 / n] * n, params)
    gains = dw.outcomes >= 0
    exact_plus = float((dw.weights * utility(dw.outcomes, params))[gains].sum())
    assert close(float(parts.c_plus), exact_plus)
    assert float(parts.c_plus) >= 0 and float(parts.c_minus) >= 0


@FAST
@given(
    cpt_params(),
    st.lists(st.tuples(sample_value, st.floats(0.0, 50.0)), min_size=1, max_size=30),
)
def test_monotone_under_first_order_dominance(params, pairs):
    x = t64([a for a, _ in pairs])
    shift = t64([s for _, s in pairs])
    before = float(cpt_estimate(x, params))
    after = float(cpt_estimate(x + shift, params))
    assert after >= before - 1e-9 * max(1.0, abs(before))


@FAST
@given(cpt_params(), sample_lists, st.randoms(use_true_random=False))
def test_permutation_invariant(params, xs, rnd):
    ys = list(xs)
    rnd.shuffle(ys)
    assert float(cpt_estimate(t64(ys), params)) == float(cpt_estimate(t64(xs), params))


@FAST
@given(
    st.lists(cpt_params(kinds=("tk",)), min_size=1, max_size=4),
    st.integers(1, 20),
    st.integers(0, 2**31 - 1),
)
def test_batched_equals_per_row_with_stacked_params(plist, B, seed):
    gen = torch.Generator().manual_seed(seed)
    x = torch.randn(len(plist), B, generator=gen, dtype=F64) * 10
    x[:, ::3] = x[:, ::3].round()  # ties and zeros
    stacked = stack_params(plist, dtype=F64)
    assert tuple(stacked.alpha.shape) == (len(plist), 1)
    batched = cpt_estimate(x, stacked)
    for g, p in enumerate(plist):
        assert close(float(batched[g]), float(cpt_estimate(x[g], p)))
    # Shared float params over a batch: same as row by row.
    shared = cpt_estimate(x, plist[0])
    for g in range(len(plist)):
        assert close(float(shared[g]), float(cpt_estimate(x[g], plist[0])))


@FAST
@given(cpt_params(), st.integers(1, 12), st.integers(1, 4), st.integers(0, 2**31 - 1))
def test_masked_equals_estimate_on_kept_samples(params, B, G, seed):
    gen = torch.Generator().manual_seed(seed)
    x = (torch.randn(G, B, generator=gen, dtype=F64) * 5).round(decimals=1)
    mask = torch.rand(G, B, generator=gen) < 0.6
    junk = torch.where(mask, x, torch.full_like(x, float("nan")))  # masked-out junk is ignored
    out = cpt_estimate_parts(junk, params, mask=mask)
    for g in range(G):
        kept = x[g][mask[g]]
        if kept.numel() == 0:
            assert float(out.value[g]) == 0.0
            continue
        ref = cpt_estimate_parts(kept, params)
        assert close(float(out.value[g]), float(ref.value))
        assert close(float(out.c_plus[g]), float(ref.c_plus))
        assert close(float(out.c_minus[g]), float(ref.c_minus))
    assert close(float(cpt_estimate(junk, params, mask=mask).sum()), float(out.value.sum()))


@FAST
@given(cpt_params(), st.integers(0, 2**31 - 1))
def test_dim_argument_and_stacked_params_along_other_dims(params, seed):
    gen = torch.Generator().manual_seed(seed)
    x = torch.randn(3, 9, 2, generator=gen, dtype=F64)  # samples along dim 1
    ref = cpt_estimate(x.permute(0, 2, 1), params)  # [3, 2]
    assert torch.allclose(cpt_estimate(x, params, dim=1), ref, rtol=1e-12, atol=1e-12)
    assert torch.allclose(cpt_estimate(x, params, dim=-2), ref, rtol=1e-12, atol=1e-12)
    if params.weighting == "tk":
        # Per-(i, k) parameters of shape [3, 1, 2]: size 1 along the sample dim.
        ps = [[params.replace(alpha=0.5 + 0.1 * i + 0.3 * k) for k in range(2)] for i in range(3)]
        flat = stack_params([p for row in ps for p in row], trailing_dims=0, dtype=F64)
        tens = {f: getattr(flat, f).reshape(3, 1, 2) for f in ("alpha", "beta", "lam")}
        tens |= {f: getattr(flat, f).reshape(3, 1, 2) for f in ("gamma", "delta")}
        got = cpt_estimate(x, params.replace(**tens), dim=1)
        for i in range(3):
            for k in range(2):
                want = float(cpt_estimate(x[i, :, k], ps[i][k]))
                assert close(float(got[i, k]), want)


def test_more_param_dims_than_samples_broadcast():
    x = torch.linspace(-5, 5, 11, dtype=F64)  # [B]
    lams = torch.tensor([[1.0], [2.0], [3.0]], dtype=F64)  # [3, 1]
    p = CPTParams.tk92().replace(lam=lams)
    out = cpt_estimate(x, p)
    assert out.shape == (3,)
    for i in range(3):
        want = float(cpt_estimate(x, CPTParams.tk92().replace(lam=float(lams[i]))))
        assert close(float(out[i]), want)


def test_min_count_gives_neutral_zero_for_sparse_rows():
    x = torch.arange(12, dtype=F64).reshape(3, 4) - 5
    mask = torch.tensor([[True] * 4, [True, True, False, False], [True, False, False, False]])
    p = CPTParams.tk92()
    full = cpt_estimate(x, p, mask=mask)
    got = cpt_estimate(x, p, mask=mask, min_count=2)
    assert got[0] == full[0] and got[1] == full[1] and got[2] == 0.0 and full[2] != 0.0
    assert torch.equal(cpt_estimate(x, p, min_count=5), torch.zeros(3, dtype=F64))
    assert torch.equal(
        cpt_estimate_parts(x, p, mask=mask, min_count=3).c_plus[1:], torch.zeros(2, dtype=F64)
    )


def test_mask_all_rows_empty_and_full():
    x = torch.randn(4, 6, dtype=F64)
    p = CPTParams.tk92()
    empty = cpt_estimate(x, p, mask=torch.zeros_like(x, dtype=torch.bool))
    assert torch.equal(empty, torch.zeros(4, dtype=F64))
    full = cpt_estimate(x, p, mask=torch.ones_like(x, dtype=torch.bool))
    assert torch.allclose(full, cpt_estimate(x, p), rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("kind", ["tk", "prelec", "identity", "pwl"])
def test_certainty_equivalent_inverts_utility(kind):
    pwl = PWL_L if kind == "pwl" else None
    p = CPTParams(0.8, 0.7, 1.7, 0.65, 0.75, weighting=kind, pwl_gain=pwl, pwl_loss=pwl)
    for xs, ps in (([10.0, -10.0], [0.3, 0.7]), ([5.0, 20.0], [0.5, 0.5]), ([-1.0], [1.0])):
        ce = certainty_equivalent(xs, ps, p)
        assert close(float(utility(t64(ce), p)), cpt_value(xs, ps, p))


# -- the reference point --------------------------------------------------------------------


@FAST
@given(cpt_params(), sample_lists, st.one_of(st.floats(-50.0, 50.0), st.integers(-3, 3).map(float)))
def test_ref_estimator_equals_exact_value_and_shift(p, xs, ref):
    """With ref: the estimator is the exact value of the empirical lottery, and equals the
    ref-0 value of the shifted samples; the batched exact value agrees with both."""
    from cptmarl.cpt import cpt_value_batched

    pr = p.replace(ref=ref)
    n = len(xs)
    est = float(cpt_estimate(t64(xs), pr))
    exact = cpt_value(xs, [1.0 / n] * n, pr)
    scale = max(1.0, max(abs(x - ref) for x in xs))
    assert abs(est - exact) <= 1e-9 * scale
    assert abs(est - float(cpt_estimate(t64(xs) - ref, p))) <= 1e-9 * scale
    batched = float(cpt_value_batched(t64(xs), torch.full((n,), 1.0 / n, dtype=F64), pr))
    assert abs(batched - exact) <= 1e-9 * scale
    ce = certainty_equivalent(xs, [1.0 / n] * n, pr)
    assert min(xs) - 1e-6 * scale <= ce <= max(xs) + 1e-6 * scale
