"""The reference point ``ref``: cptmarl.cpt against tests/data/cpt_reference_ref_values.json.

The expected numbers come from tests/data/make_cpt_ref_values.py (mpmath, 50 digits, from the
definition, two methods; no cptmarl code). Tolerance: relative 1e-9 (absolute below 1).
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch
from torch.autograd import gradcheck

from cptmarl.cpt import (
    CPTParams,
    certainty_equivalent,
    cpt_estimate,
    cpt_estimate_parts,
    cpt_value,
    cpt_value_batched,
    cpt_value_tensor,
    decision_weights,
    inverse_utility,
    stack_params,
    utility,
)
from cptmarl.errors import UserError

REF = json.loads((Path(__file__).parent / "data" / "cpt_reference_ref_values.json").read_text())
F64 = torch.float64


def close(actual: float, expected: float, rel: float = 1e-9) -> bool:
    return abs(actual - expected) <= rel * max(1.0, abs(expected))


def params_of(name: str, ref: float) -> CPTParams:
    return CPTParams(**REF["parameter_sets"][name], ref=ref)


def cid(c: dict) -> str:
    return f"{c['params']}-{c.get('lottery', c.get('samples'))}-ref{c['ref']:g}"


def test_reference_file_has_nonzero_refs():
    refs = {c["ref"] for c in REF["cases"]}
    assert {10.0, -20.0, 37.5} <= refs
    assert len(REF["cases"]) >= 100 and len(REF["sample_cases"]) >= 30


@pytest.mark.parametrize("case", REF["cases"], ids=cid)
def test_value_weights_and_ce(case):
    lot = REF["lotteries"][case["lottery"]]
    p = params_of(case["params"], case["ref"])
    v = cpt_value(lot["outcomes"], lot["probs"], p)
    assert close(v, case["cpt_value"]), (v, case["cpt_value"])
    dw = decision_weights(lot["outcomes"], lot["probs"], p)
    assert dw.outcomes.tolist() == [x for x, _ in case["decision_weights"]]
    for got, (_, want) in zip(dw.weights.tolist(), case["decision_weights"], strict=True):
        assert close(got, want), (got, want)
    ce = certainty_equivalent(lot["outcomes"], lot["probs"], p)
    assert close(ce, case["certainty_equivalent"]), (ce, case["certainty_equivalent"])


@pytest.mark.parametrize("name", sorted(REF["parameter_sets"]))
def test_batched_lottery_value(name):
    """cpt_value_batched: every (lottery, ref) of one parameter set in one call (padded with
    zero-probability outcomes), with a stacked tensor ref."""
    cases = [c for c in REF["cases"] if c["params"] == name]
    m = max(len(REF["lotteries"][c["lottery"]]["outcomes"]) for c in cases)
    xs = torch.zeros(len(cases), m, dtype=F64)
    ps = torch.zeros(len(cases), m, dtype=F64)
    for i, c in enumerate(cases):
        lot = REF["lotteries"][c["lottery"]]
        k = len(lot["outcomes"])
        xs[i, :k] = torch.tensor(lot["outcomes"], dtype=F64)
        ps[i, :k] = torch.tensor(lot["probs"], dtype=F64)
        xs[i, k:] = -7.0  # padding outcomes with probability 0 change nothing
    base = CPTParams(**REF["parameter_sets"][name])
    stacked = stack_params([base.replace(ref=c["ref"]) for c in cases], dtype=F64)
    got = cpt_value_batched(xs, ps, stacked)
    for g, c in zip(got.tolist(), cases, strict=True):
        assert close(g, c["cpt_value"]), (cid(c), g, c["cpt_value"])


@pytest.mark.parametrize("case", REF["sample_cases"], ids=cid)
def test_estimator_parts(case):
    x = torch.tensor(REF["samples"][case["samples"]], dtype=F64)
    p = params_of(case["params"], case["ref"])
    parts = cpt_estimate_parts(x, p)
    assert close(float(parts.value), case["value"])
    assert close(float(parts.c_plus), case["c_plus"])
    assert close(float(parts.c_minus), case["c_minus"])
    assert close(float(cpt_estimate(x, p)), case["value"])


@pytest.mark.parametrize("name", sorted(REF["parameter_sets"]))
def test_estimator_batched_masked_with_tensor_ref(name):
    """All sample cases of a parameter set as rows [G, B] padded with masked junk, one ref per
    row as a [G, 1] tensor, with and without the mask; rows below min_count give 0."""
    cases = [c for c in REF["sample_cases"] if c["params"] == name]
    B = max(len(REF["samples"][c["samples"]]) for c in cases) + 3
    rows = torch.full((len(cases), B), float("nan"), dtype=F64)
    mask = torch.zeros(len(cases), B, dtype=torch.bool)
    for i, c in enumerate(cases):
        s = torch.tensor(REF["samples"][c["samples"]], dtype=F64)
        rows[i, 1 : 1 + len(s)] = s
        mask[i, 1 : 1 + len(s)] = True
    ref = torch.tensor([[c["ref"]] for c in cases], dtype=F64)
    p = CPTParams(**REF["parameter_sets"][name], ref=ref)
    out = cpt_estimate_parts(rows, p, mask=mask)
    for i, c in enumerate(cases):
        assert close(float(out.value[i]), c["value"])
        assert close(float(out.c_plus[i]), c["c_plus"])
        assert close(float(out.c_minus[i]), c["c_minus"])
    value = cpt_estimate(rows, p, mask=mask, min_count=9)
    for v, c in zip(value.tolist(), cases, strict=True):
        n = len(REF["samples"][c["samples"]])
        assert v == 0.0 if n < 9 else close(v, c["value"])
    # transposed layout: samples [B, G], ref [1, G], dim=0
    out_t = cpt_estimate(rows.T.contiguous(), p.replace(ref=ref.T), dim=0, mask=mask.T)
    assert torch.allclose(out_t, out.value, rtol=1e-12, atol=0)


def test_ref_shift_identity():
    """CPT relative to ref of X equals CPT relative to 0 of X - ref (every function)."""
    p = CPTParams.tk92()
    xs, ps = [30.0, 0.0, -12.0, 55.0], [0.25, 0.25, 0.25, 0.25]
    for ref in (10.0, -3.0, 55.0):
        pr = p.replace(ref=ref)
        shifted = [x - ref for x in xs]
        assert close(cpt_value(xs, ps, pr), cpt_value(shifted, ps, p), 1e-13)
        assert close(
            certainty_equivalent(xs, ps, pr), ref + certainty_equivalent(shifted, ps, p), 1e-13
        )
        t = torch.tensor(xs, dtype=F64)
        assert torch.equal(utility(t, pr), utility(t - ref, p))
        assert close(float(cpt_estimate(t, pr)), float(cpt_estimate(t - ref, p)), 1e-13)
        assert torch.allclose(inverse_utility(utility(t, pr), pr), t, rtol=1e-12)


def test_sure_outcome_at_ref_is_worth_zero_and_ce_is_exact():
    p = CPTParams.tk92().replace(ref=25.0)
    assert cpt_value([25.0], [1.0], p) == 0.0
    assert close(certainty_equivalent([40.0], [1.0], p), 40.0, 1e-13)
    assert close(certainty_equivalent([5.0], [1.0], p), 5.0, 1e-13)


def test_ref_moves_gains_into_losses():
    """With ref = 10 the win-30/lose-0 lottery has a loss; loss aversion lowers its value."""
    p = CPTParams.tk92()
    assert cpt_value([30.0, 0.0], [0.5, 0.5], p) > 0
    assert cpt_value([30.0, 0.0], [0.5, 0.5], p.replace(ref=10.0)) < 0


def test_presets_keep_ref_zero_and_from_dict_reads_ref():
    from cptmarl.cpt import PRESETS

    assert all(p.ref == 0.0 for p in PRESETS.values())
    assert CPTParams.from_dict({"alpha": 1, "beta": 1, "lam": 1, "ref": 3}).ref == 3.0
    d = {"alpha": 0.88, "beta": 0.88, "lambda": 2.25, "w_plus": {"kind": "tk", "gamma": 0.61}}
    assert CPTParams.from_dict({**d, "ref": -4}).ref == -4.0
    assert CPTParams.tk92().to_dict()["ref"] == 0.0
    assert CPTParams.tk92() != CPTParams.tk92().replace(ref=1.0)


@pytest.mark.parametrize(
    "bad", [float("nan"), float("inf"), torch.tensor([1.0, float("-inf")]), "ten"]
)
def test_ref_validation(bad):
    with pytest.raises(UserError, match="ref must be"):
        CPTParams(1.0, 1.0, 1.0, ref=bad)


def test_ref_stack_and_to():
    ps = [CPTParams.tk92().replace(ref=r) for r in (0.0, 10.0, -5.0)]
    s = stack_params(ps, dtype=F64)
    assert s.ref.shape == (3, 1) and s.ref.flatten().tolist() == [0.0, 10.0, -5.0]
    assert s.to(torch.float32).ref.dtype == torch.float32
    # all refs the float 0: the stacked ref stays the float 0 (no shift on the fast path)
    assert stack_params([CPTParams.tk92()] * 3).ref == 0.0
    r = torch.tensor(0.0, requires_grad=True)  # a tensor ref is stacked (gradients flow)
    assert stack_params([CPTParams.tk92().replace(ref=r)] * 2).ref.shape == (2, 1)


def test_gradcheck_through_ref():
    """d/d ref of the exact value, the batched value and the estimator (float64 gradcheck),
    away from the kinks where ref equals an outcome."""
    base = CPTParams(0.8, 0.7, 2.0, 0.6, 0.7)
    xs = torch.tensor([30.0, 0.0, -12.0, 55.0, 7.5], dtype=F64)
    ps = torch.tensor([0.1, 0.3, 0.2, 0.15, 0.25], dtype=F64)

    def exact(ref):
        return cpt_value_tensor(xs, ps, base.replace(ref=ref, validate=False))

    def batched(ref):
        return cpt_value_batched(xs.expand(3, 5), ps, base.replace(ref=ref, validate=False))

    def est(ref):
        p = base.replace(ref=ref, validate=False)
        return torch.cat(
            [
                cpt_estimate(xs.expand(3, 5), p),
                cpt_estimate_parts(xs, p.replace(ref=ref[:1])).c_minus.reshape(1),
            ]
        )

    r0 = torch.tensor(3.3, dtype=F64, requires_grad=True)
    assert gradcheck(exact, (r0,))
    r3 = torch.tensor([[3.3], [-20.1], [41.0]], dtype=F64, requires_grad=True)
    assert gradcheck(batched, (r3,))
    assert gradcheck(est, (r3,))
    # the gradient is right, not only consistent: dC/dref = -sum_i pi_i u'(x_i - ref)
    (g,) = torch.autograd.grad(exact(r0), r0)
    dw = decision_weights(xs, ps, base.replace(ref=3.3))
    z = (dw.outcomes - 3.3).requires_grad_(True)
    (du,) = torch.autograd.grad(utility(z, base).sum(), z)
    assert close(float(g), float(-(dw.weights * du).sum()), 1e-12)
