"""A run is a function of its seed, config and thread count (docs/learner.md, "Repeatable runs").

Twice the same: the policies' weights are bitwise equal, eager and compiled (each mode against
itself), and a seed trains the same whether other seeds are stacked beside it.
"""

from __future__ import annotations

import dataclasses

import pytest
import torch

from cptmarl.training.config import build_config
from cptmarl.training.io import latest_policy, load_checkpoint
from cptmarl.training.runner import train


def _config(seeds, **overrides):
    data = {
        "env": "auction",
        "env_kwargs": {"n_bidders": 2, "v_max": 100},
        "variant": "distributional",
        "agents": [
            {"alpha": 0.88, "beta": 0.88, "lam": 2.25, "gamma": 0.61, "delta": 0.69},
            {"policy": "bne"},
        ],
        "distribution": "mixture",
        "n_atoms": 4,
        "iterations": 3,
        "num_envs": 16,
        "steps_per_iteration": 2,
        "updates_per_iteration": 4,
        "batch_size": 32,
        "buffer_size": 512,
        "hidden": [16, 16],
        "threads": 1,
        "compile": False,
        "action_search": 4,
        "action_search_rows": 8,
        "seeds": list(seeds),
    }
    data.update(overrides)
    return build_config(data)


def _policy(run_dir) -> dict[str, torch.Tensor]:
    state = load_checkpoint(latest_policy(run_dir))
    return {k: v for k, v in state["actor"].items() if isinstance(v, torch.Tensor)}


def _same(a: dict, b: dict) -> bool:
    return a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)


def test_the_same_seed_trains_the_same_policy_twice(tmp_path):
    config = _config([3, 4])
    first = _policy(train(config, tmp_path / "a", progress=False))
    second = _policy(train(config, tmp_path / "b", progress=False))
    assert _same(first, second)
    others = dataclasses.replace(config, seeds=(5, 6))
    other = _policy(train(others, tmp_path / "c", progress=False))
    assert not _same(first, other)  # the comparison can fail: other seeds differ


def test_a_seed_trains_the_same_beside_other_seeds(tmp_path):
    alone = _policy(train(_config([4]), tmp_path / "alone", progress=False))
    stacked = _policy(train(_config([3, 4]), tmp_path / "stacked", progress=False))
    # stacked networks hold seed-major rows: seed 4 is the second of the two groups
    for k, v in alone.items():
        assert torch.equal(v[0], stacked[k][1]), k


@pytest.mark.slow
def test_a_compiled_run_repeats_itself(tmp_path):
    config = _config([3], compile=True)
    first = _policy(train(config, tmp_path / "a", progress=False))
    second = _policy(train(config, tmp_path / "b", progress=False))
    assert _same(first, second)
