"""float32 vs float64 agreement, and CUDA (skipped without a CUDA device)."""

from __future__ import annotations

import pytest
import torch

from cptmarl.cpt import CPTParams, cpt_estimate, cpt_estimate_parts, stack_params

PARAMS = [
    CPTParams.tk92(),
    CPTParams(0.9, 0.6, 1.5, 0.69, 0.61),
    CPTParams(0.88, 0.88, 2.25, 0.65, 0.75, weighting="prelec"),
    CPTParams.risk_neutral(),
]


@pytest.mark.parametrize("params", PARAMS, ids=lambda p: p.weighting)
@pytest.mark.parametrize("shape", [(8, 128), (3, 1000)])
def test_float32_matches_float64(params, shape):
    gen = torch.Generator().manual_seed(0)
    x64 = torch.randn(shape, generator=gen, dtype=torch.float64) * 20
    x64[:, :10] = 0.0
    ref = cpt_estimate(x64, params)
    got = cpt_estimate(x64.float(), params)
    assert got.dtype == torch.float32
    scale = x64.abs().mean(dim=-1) ** 0.5 + 1
    assert ((got.double() - ref).abs() <= 2e-5 * scale).all()


def test_float32_matches_float64_masked_and_stacked():
    gen = torch.Generator().manual_seed(1)
    x64 = torch.randn(4, 257, generator=gen, dtype=torch.float64) * 5
    mask = torch.rand(4, 257, generator=gen) < 0.4
    ps = [PARAMS[0], PARAMS[1], PARAMS[0], PARAMS[1]]
    ref = cpt_estimate(x64, stack_params(ps, dtype=torch.float64), mask=mask)
    got = cpt_estimate(x64.float(), stack_params(ps, dtype=torch.float32), mask=mask)
    assert got.dtype == torch.float32
    assert torch.allclose(got.double(), ref, rtol=1e-5, atol=1e-5)
    shifted = [p.replace(ref=r) for p, r in zip(ps, (3.0, -2.5, 0.0, 7.0), strict=True)]
    ref = cpt_estimate(x64, stack_params(shifted, dtype=torch.float64), mask=mask)
    got = cpt_estimate(x64.float(), stack_params(shifted, dtype=torch.float32), mask=mask)
    assert torch.allclose(got.double(), ref, rtol=1e-5, atol=1e-5)


@pytest.mark.cuda
@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")
@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_cuda_matches_cpu(dtype):
    gen = torch.Generator().manual_seed(2)
    x = (torch.randn(6, 513, generator=gen, dtype=dtype) * 10).round(decimals=1)
    mask = torch.rand(6, 513, generator=gen) < 0.7
    mask[0] = False
    # (with a reference point per row: ref = -2 .. 3, a [6, 1] tensor moved to the device)
    p = stack_params([PARAMS[i % 2].replace(ref=i - 2.0) for i in range(6)], dtype=dtype)
    cpu = cpt_estimate_parts(x, p, mask=mask)
    xc = x.cuda().requires_grad_(True)
    pc = p.to("cuda")
    dev = cpt_estimate_parts(xc, pc, mask=mask.cuda())
    for a, b in zip(cpu, dev, strict=True):
        assert b.device.type == "cuda"
        assert torch.allclose(a, b.cpu(), rtol=1e-5, atol=1e-5)
    assert torch.allclose(
        cpt_estimate(x, PARAMS[0]), cpt_estimate(x.cuda(), PARAMS[0]).cpu(), rtol=1e-5, atol=1e-5
    )
    dev.value.sum().backward()
    assert torch.isfinite(xc.grad).all()
