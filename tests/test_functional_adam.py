"""The compiled update's Adam (tensor arithmetic on the optimiser's own state) is torch's."""

from __future__ import annotations

import pytest
import torch

from cptmarl.agents.functional_adam import adam_scales, adam_state, adam_step_, init_adam_state


def test_adam_step_is_torchs_fused_adam():
    torch.manual_seed(0)
    shapes = [(3, 5, 4), (3, 1, 4), (7,)]
    ours = [torch.randn(s) for s in shapes]
    theirs = [p.clone() for p in ours]
    reference = torch.optim.Adam(theirs, lr=3e-3, betas=(0.8, 0.99), eps=1e-7, fused=True)
    mine = torch.optim.Adam(ours, lr=3e-3, betas=(0.8, 0.99), eps=1e-7, fused=True)
    init_adam_state(mine)
    params, exp_avgs, exp_avg_sqs, steps = adam_state(mine)
    for _ in range(6):
        grads = [torch.randn(s) for s in shapes]
        for p, g in zip(theirs, grads, strict=True):
            p.grad = g.clone()
        reference.step()
        adam_step_(
            params, grads, exp_avgs, exp_avg_sqs, steps, lr=3e-3, betas=(0.8, 0.99), eps=1e-7
        )
    for p, q in zip(ours, theirs, strict=True):
        torch.testing.assert_close(p, q, rtol=1e-6, atol=1e-6)
    for p, q in zip(ours, theirs, strict=True):
        for key in ("exp_avg", "exp_avg_sq", "step"):
            torch.testing.assert_close(mine.state[p][key], reference.state[q][key])


def test_adam_scales_are_the_bias_corrections():
    step_size, root = adam_scales(torch.tensor(3.0), 1e-3, 0.9, 0.999)
    assert float(step_size) == pytest.approx(1e-3 / (1 - 0.9**3), rel=1e-6)
    assert float(root) == pytest.approx((1 - 0.999**3) ** 0.5, rel=1e-6)
