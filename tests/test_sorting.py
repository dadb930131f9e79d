"""cptmarl.cpt.sorting: the sort every CPT estimate and distributional update runs."""

from __future__ import annotations

import pytest
import torch

from cptmarl.cpt.sorting import argsort_last, sort_last


@pytest.mark.parametrize("shape", [(7,), (3, 5, 64), (2, 1), (4, 0)])
@pytest.mark.parametrize("dtype", [torch.float32, torch.float64, torch.bfloat16])
@pytest.mark.parametrize("ties", [False, True])
def test_sort_last_equals_torch_sort_with_its_gradient(shape, dtype, ties):
    g = torch.Generator().manual_seed(0)
    x = torch.randn(shape, generator=g, dtype=dtype)
    if ties and shape[-1] > 2:
        x[..., :2] = x[..., 2:3]  # three equal samples in every row
    x1, x2 = x.clone().requires_grad_(), x.clone().requires_grad_()
    ours, ref = sort_last(x1), torch.sort(x2, dim=-1).values
    assert torch.equal(ours, ref)
    if not x.numel():
        return
    w = torch.randn(shape, generator=g, dtype=dtype)
    (g1,) = torch.autograd.grad((ours * w).sum(), x1)
    (g2,) = torch.autograd.grad((ref * w).sum(), x2)
    if ties:  # tied samples may be ordered differently: the same gradient over each tie
        torch.testing.assert_close(g1.sum(-1), g2.sum(-1))
        torch.testing.assert_close(g1[..., 3:], g2[..., 3:])
    else:
        torch.testing.assert_close(g1, g2, rtol=0, atol=0)


def test_sort_last_of_a_strided_view_and_nan_last():
    x = torch.tensor([[3.0, float("nan"), -1.0], [2.0, 0.5, 9.0]]).t()  # [3, 2], strided
    ours = sort_last(x)
    ref = torch.sort(x, dim=-1).values
    assert torch.equal(ours.isnan(), ref.isnan())
    assert torch.equal(ours.nan_to_num(), ref.nan_to_num())
    assert sort_last(torch.tensor([[float("nan"), 1.0, -2.0]])).isnan()[0, -1]


def test_argsort_last_is_a_well_formed_custom_op():
    """What torch.compile relies on: schema, fake (meta) kernel, no autograd of its own."""
    x = torch.randn(4, 3, 16).transpose(1, 2)
    result = torch.library.opcheck(argsort_last, (x,))
    assert all(v == "SUCCESS" for v in result.values()), result
    assert argsort_last(x).is_contiguous()


@pytest.mark.cuda
@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")
def test_cuda_sorts_like_the_cpu():
    x = torch.randn(5, 64)
    assert torch.equal(sort_last(x.cuda()).cpu(), sort_last(x))
