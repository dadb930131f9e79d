"""The action average of actors: the record and the network fitted to it."""

from __future__ import annotations

import torch

from cptmarl.agents.networks import StackedMLP
from cptmarl.agents.policy_average import ActionRecord, fit_action_average


def two_iterates(rows: int = 2048):
    """Two actors' records on the same observation distribution, per group: group 0 acted
    0.6x and -0.2; group 1 acted 0.5 and -0.5x. Their means: 0.3x - 0.1 and 0.25 - 0.25x."""
    gen = torch.Generator().manual_seed(3)
    record = ActionRecord()
    first = [lambda x: 0.6 * x, lambda x: 0.5 + 0 * x]
    second = [lambda x: -0.2 + 0 * x, lambda x: -0.5 * x]
    for acts in (first, second):
        x = torch.rand(2, rows, 1, generator=gen) * 2 - 1
        record.add(x, torch.stack([acts[g](x[g]) for g in range(2)]))
    return record


def test_the_fit_is_the_mean_of_the_recorded_actions():
    record = two_iterates()
    init = StackedMLP(2, 1, (32, 32), 1, True, [torch.Generator().manual_seed(0)])
    net = fit_action_average(init, *record.tensors(), steps=600, batch=256, lr=3e-3)
    grid = torch.linspace(-0.9, 0.9, 37).view(1, -1, 1).expand(2, -1, 1)
    mean = torch.stack([0.3 * grid[0] - 0.1, 0.25 - 0.25 * grid[1]])
    err = (net(grid) - mean).abs().mean(dim=(1, 2))
    assert err.max() < 0.02, err  # measured 0.0051 and 0.0045 (sampling noise of the record)
    # each group fitted its own mean, far from either recorded iterate
    assert (net(grid)[0] - 0.6 * grid[0]).abs().mean() > 0.1
    assert not net.weights[0].requires_grad and init.weights[0].requires_grad


def test_the_fit_is_deterministic_and_leaves_its_start_alone():
    record = two_iterates(64)
    init = StackedMLP(2, 1, (8,), 1, True, [torch.Generator().manual_seed(1)])
    before = [p.clone() for p in init.tensors()]
    a = fit_action_average(init, *record.tensors(), steps=20)
    b = fit_action_average(init, *record.tensors(), steps=20)
    assert all(torch.equal(x, y) for x, y in zip(a.tensors(), b.tensors(), strict=True))
    assert all(torch.equal(x, y) for x, y in zip(init.tensors(), before, strict=True))


def test_the_record_survives_its_state_dict():
    record = two_iterates(16)
    again = ActionRecord()
    again.load_state_dict(record.state_dict(), torch.device("cpu"))
    assert len(again) == 2
    for x, y in zip(record.tensors(), again.tensors(), strict=True):
        assert torch.equal(x, y)
    empty = ActionRecord()
    empty.load_state_dict(ActionRecord().state_dict(), torch.device("cpu"))
    assert len(empty) == 0
