"""The replay memory: successors derived exactly, growth with use, float16, disk, old layouts."""

from __future__ import annotations

import csv
import dataclasses
import shutil
from pathlib import Path

import pytest
import torch

from cptmarl.agents.replay import MIN_GROWTH, ReplayBuffer
from cptmarl.errors import UserError
from cptmarl.training.config import load_config
from cptmarl.training.runner import CHECKPOINT, Trainer, train

LEGACY = Path(__file__).parent / "data" / "legacy_replay_v1"
TIMING = ("env_steps_per_s", "updates_per_s", "wall_s", "cpu_s")
S, E, N, D, A = 2, 3, 2, 4, 1


def _rollouts(buf: ReplayBuffer, iterations: int, steps: int, g: torch.Generator) -> list:
    """Runner-like rollouts with episodes of random lengths (same-step auto-reset) and a reset
    at each iteration's start; returns every row's true successor, in write order."""
    successors = []
    next_id = 0
    for _ in range(iterations):
        obs = torch.rand(S, E, N, D, generator=g)
        ids = next_id + torch.arange(E).expand(S, E).clone()
        next_id += E
        for t in range(steps):
            final = torch.rand(S, E, N, D, generator=g)
            ended = torch.rand(S, E, generator=g) < 0.3
            buf.add(
                obs,
                torch.rand(S, E, N, A, generator=g),
                torch.rand(S, E, N, generator=g),
                final,
                ended,
                ended,
                ids,
                last=t == steps - 1,
                any_ended=bool(ended.any()),
            )
            buf.finish_episodes(ended, ids, torch.rand(S, E, N, generator=g))
            successors.append(final)
            new_ids = next_id + torch.cumsum(ended.long(), 1) - 1
            next_id += int(ended.sum(1).max())
            ids = torch.where(ended, new_ids, ids)
            reset = torch.rand(S, E, N, D, generator=g)
            obs = torch.where(ended[..., None, None], reset, final)
    return successors


def _stored_successors(successors: list, capacity: int, size: int, pos: int) -> torch.Tensor:
    """The true successors ``[S, size, N, D]`` of the rows the ring holds, by position."""
    flat = torch.cat(successors, dim=1)  # [S, rows written, N, D]
    written = flat.shape[1]
    out = torch.empty(S, size, N, D)
    for p in range(size):
        # the newest write to position p
        last = max(w for w in range(written) if w % capacity == p)
        out[:, p] = flat[:, last]
    assert written % capacity == pos
    return out


@pytest.mark.parametrize("capacity", [5, 30, 45, 1000])  # E < C < 2E, wrapped, unwrapped
def test_derived_successors_are_the_true_ones_bit_for_bit(capacity):
    # episodes last at most the 6 steps of an iteration (see ReplayBuffer)
    buf = ReplayBuffer(S, capacity, N, D, A, episode_slots=capacity + E * (6 + 2))
    successors = _rollouts(buf, iterations=3, steps=6, g=torch.Generator().manual_seed(3))
    truth = _stored_successors(successors, capacity, buf.size, buf.pos)
    for s in range(S):
        got = buf.rows(s, torch.arange(buf.size)).next_obs[0]
        assert torch.equal(got, truth[s])


def test_memory_grows_with_the_rows_stored_and_stops_at_capacity():
    capacity = 3 * MIN_GROWTH
    buf = ReplayBuffer(S, capacity, N, D, A)
    assert buf.nbytes() == 0
    _rollouts(buf, iterations=1, steps=2, g=torch.Generator().manual_seed(0))
    assert buf.allocated == MIN_GROWTH and buf.obs.shape[1] == MIN_GROWTH
    small = buf.nbytes()
    _rollouts(buf, iterations=1, steps=MIN_GROWTH // E + 1, g=torch.Generator().manual_seed(1))
    assert buf.allocated == 2 * MIN_GROWTH and buf.nbytes() > small
    _rollouts(buf, iterations=1, steps=capacity // E + 5, g=torch.Generator().manual_seed(2))
    assert buf.allocated == capacity == buf.size


def test_float16_observations_are_rounded_and_half_the_size():
    g = torch.Generator().manual_seed(4)
    exact, half = ReplayBuffer(S, 60, N, D, A), ReplayBuffer(S, 60, N, D, A, obs_dtype="float16")
    _rollouts(exact, 2, 6, torch.Generator().manual_seed(4))
    _rollouts(half, 2, 6, torch.Generator().manual_seed(4))
    assert half.obs.element_size() == 2 and half.final_obs.dtype == torch.float16
    gens = [torch.Generator().manual_seed(s) for s in (1, 2)]
    gens2 = [torch.Generator().manual_seed(s) for s in (1, 2)]
    a, b = exact.sample(50, gens), half.sample(50, gens2)
    assert b.obs.dtype == b.next_obs.dtype == torch.float32
    assert torch.equal(b.obs, a.obs.half().float()) and torch.equal(
        b.next_obs, a.next_obs.half().float()
    )
    assert not torch.equal(b.obs, a.obs)  # inexact, as documented
    del g


def test_disk_storage_samples_what_memory_does_and_keeps_its_files_in_the_directory(tmp_path):
    mem = ReplayBuffer(S, 40, N, D, A)
    disk = ReplayBuffer(S, 40, N, D, A, storage="disk", directory=tmp_path / "replay")
    _rollouts(mem, 3, 6, torch.Generator().manual_seed(5))
    _rollouts(disk, 3, 6, torch.Generator().manual_seed(5))
    slots = disk.slots  # the rows' observations, then the episodes' final ones
    assert (tmp_path / "replay" / "observations.bin").stat().st_size == S * (40 + slots) * N * D * 4
    gens = [torch.Generator().manual_seed(s) for s in (1, 2)]
    gens2 = [torch.Generator().manual_seed(s) for s in (1, 2)]
    for a, b in zip(mem.sample_batches(3, 9, gens), disk.sample_batches(3, 9, gens2), strict=True):
        for field in a.__dataclass_fields__:
            assert torch.equal(getattr(a, field), getattr(b, field)), field
    restored = ReplayBuffer(S, 40, N, D, A, storage="disk", directory=tmp_path / "again")
    restored.load_state_dict(disk.state_dict())
    one, two = disk.rows(1, torch.arange(40)), restored.rows(1, torch.arange(40))
    assert all(torch.equal(getattr(one, f), getattr(two, f)) for f in one.__dataclass_fields__)


def _spread(**kw):
    base = dict(
        env="spread",
        env_kwargs={"max_steps": 4},
        iterations=2,
        num_envs=3,
        steps_per_iteration=6,
        updates_per_iteration=2,
        batch_size=8,
        buffer_size=30,
        hidden=[8],
        seeds=[0, 1],
        compile=False,
    )
    base.update(kw)
    return load_config(base)


@pytest.mark.parametrize(
    ("settings", "message"),
    [
        ({"replay_storage": "ssd"}, "replay_storage must be one of memory, disk, got 'ssd'"),
        ({"replay_obs_dtype": "int8"}, "replay_obs_dtype must be one of float32, float16"),
    ],
)
def test_bad_replay_settings_are_one_line_errors(settings, message):
    with pytest.raises(UserError, match=message):
        _spread(**settings)


def test_a_buffer_that_cannot_fit_even_lazily_is_refused_before_training(tmp_path, monkeypatch):
    import cptmarl.training.replay_memory as memory

    config = _spread(buffer_size=10**6, iterations=10**6)
    monkeypatch.setattr(memory, "free_memory", lambda device: 10**6)
    with pytest.raises(UserError, match=r"needs .* GB but about 0.001 GB are free .*buffer_size"):
        train(config, tmp_path / "mem", progress=False)
    monkeypatch.setattr(memory, "free_disk", lambda directory: 10**6)
    with pytest.raises(UserError, match=r"on disk but about 0.001 GB are free .*buffer_size"):
        train(dataclasses.replace(config, replay_storage="disk"), tmp_path / "disk", progress=False)
    assert not (tmp_path / "mem" / "metrics.csv").exists()


def test_a_run_that_stores_few_rows_is_not_refused_for_its_capacity(monkeypatch):
    import cptmarl.training.replay_memory as memory

    # 2 iterations write 36 rows of the 10^6: about 5 kB per seed, not 100 MB
    monkeypatch.setattr(memory, "free_memory", lambda device: 10**6)
    Trainer(_spread(buffer_size=10**6)).run_iteration()


def _rows(path: Path) -> list[dict]:
    with open(path) as f:
        return [{k: v for k, v in r.items() if k not in TIMING} for r in csv.DictReader(f)]


@pytest.mark.parametrize("storage", ["memory", "disk"])
def test_a_checkpoint_of_the_old_layout_resumes_to_the_old_uninterrupted_run(tmp_path, storage):
    """tests/data/legacy_replay_v1: written by the code before observations were stored once
    (make_fixture.py), at iteration 2 of 4 of a run whose episodes end inside iterations."""
    run = tmp_path / "run"
    shutil.copytree(LEGACY, run, ignore=shutil.ignore_patterns("*.py", "uninterrupted*"))
    config = load_config(run / "config.yaml")
    if storage == "disk":  # a key the old checkpoint does not have: only the default matches
        with pytest.raises(UserError, match="different config"):
            train(
                dataclasses.replace(config, replay_storage="disk"), run, resume=True, progress=False
            )
        return
    train(config, run, resume=True, progress=False)
    got, want = _rows(run / "metrics.csv"), _rows(LEGACY / "uninterrupted_metrics.csv")
    assert [r.keys() for r in got] == [r.keys() for r in want]
    for g, w in zip(got, want, strict=True):
        # the same numbers; the learner has since computed the critic's first layer in another
        # order (own_action_mlp), which moves float32 losses by rounding (6e-8 measured)
        numbers = {k: _number(v) for k, v in g.items()}
        assert numbers == pytest.approx({k: _number(v) for k, v in w.items()}, rel=1e-6, abs=1e-6)
    assert (run / CHECKPOINT).exists()


def _number(v: str):
    try:
        return float(v)
    except ValueError:
        return v


@pytest.mark.parametrize("storage", ["memory", "disk"])
def test_resume_is_exact_with_each_storage(tmp_path, storage):
    config = _spread(iterations=4, checkpoint_every=2, replay_storage=storage)
    half = tmp_path / "half"

    def keep(trainer):  # the run directory as a run killed after iteration 2 leaves it
        if trainer.iteration == 2:
            shutil.copytree(tmp_path / "whole", half, ignore=shutil.ignore_patterns("replay"))

    whole = train(config, tmp_path / "whole", progress=False, on_iteration=keep)
    train(config, half, resume=True, progress=False)
    assert _rows(half / "metrics.csv") == _rows(whole / "metrics.csv")
    assert (half / "replay" / "observations.bin").exists() == (storage == "disk")
