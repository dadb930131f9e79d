"""Checkpoints: safe loading, one-line errors for bad files, compact buffer, exact resume."""

from __future__ import annotations

import csv
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch

from cptmarl.agents.replay import ReplayBuffer
from cptmarl.cli import main
from cptmarl.errors import UserError
from cptmarl.training import io
from cptmarl.training.config import load_config
from cptmarl.training.runner import CHECKPOINT, train

ROOT = Path(__file__).resolve().parents[1]
TIMING = ("env_steps_per_s", "updates_per_s", "wall_s", "cpu_s")


def tiny(**kw):
    base = dict(
        env="auction",
        env_kwargs={"n_bidders": 2},
        variant="cpt",
        agents="tk92",
        iterations=3,
        num_envs=4,
        steps_per_iteration=2,
        updates_per_iteration=2,
        batch_size=8,
        buffer_size=64,
        hidden=[8],
        checkpoint_every=1,
        seeds=[0, 1],
    )
    base.update(kw)
    return load_config(base)


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("ckpt") / "run"
    train(tiny(), out, progress=False)
    return out


def one_line_error(argv, capsys) -> str:
    code = main(argv)
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert code == 2, captured
    assert len(lines) == 1 and "Traceback" not in captured.err, captured.err
    return lines[0]


def test_written_checkpoints_load_with_weights_only(run_dir):
    state = io.load_checkpoint(run_dir / CHECKPOINT)
    assert state["kind"] == "trainer" and state["version"] == io.CHECKPOINT_VERSION
    assert state["iteration"] == 3 and state["config"]["env"] == "auction"
    torch.load(run_dir / CHECKPOINT, weights_only=True)  # nothing beyond tensors and plain data
    policy = io.load_checkpoint(run_dir)  # a run directory: its latest policy
    assert policy["kind"] == "policy" and policy["iteration"] == 3
    assert policy["agent_names"] == ["bidder_0", "bidder_1"] and policy["seeds"] == [0, 1]
    assert policy["obs_dims"] == [1, 1] and policy["action_dims"] == [1, 1]


def _copy_run(run_dir: Path, dst: Path) -> Path:
    import shutil

    shutil.copytree(run_dir, dst)
    (dst / "finished.json").unlink()  # so that --resume really loads the checkpoint
    return dst


def _resume_argv(run: Path) -> list[str]:
    return ["train", "--out", str(run), "--resume", "--quiet"]


def test_truncated_checkpoint_is_one_line_on_resume(run_dir, tmp_path, capsys):
    run = _copy_run(run_dir, tmp_path / "r")
    ckpt = run / CHECKPOINT
    ckpt.write_bytes(ckpt.read_bytes()[: ckpt.stat().st_size // 2])
    line = one_line_error(_resume_argv(run), capsys)
    assert str(ckpt) in line and "cannot be read" in line and "train the run again" in line


def test_tampered_checkpoint_is_refused_and_runs_nothing(tmp_path, capsys):
    marker = tmp_path / "code-ran"

    class Payload:
        def __reduce__(self):
            return (os.mkdir, (str(marker),))

    bad = tmp_path / "evil.pt"
    torch.save({"format": io.CHECKPOINT_FORMAT, "version": 2, "x": Payload()}, bad)
    with pytest.raises(UserError, match="refused") as err:
        io.load_checkpoint(bad)
    assert str(bad) in str(err.value) and "\n" not in str(err.value)
    assert not marker.exists()


def test_tampered_policy_in_a_run_is_one_line_in_evaluate(run_dir, tmp_path, capsys):
    run = _copy_run(run_dir, tmp_path / "r")
    policy = io.latest_policy(run)
    torch.save({"actor": torch.nn.Linear(1, 1)}, policy)  # a module object: not plain data
    line = one_line_error(["evaluate", str(run), "--episodes", "1"], capsys)
    assert str(policy) in line and "refused" in line


@pytest.mark.parametrize(
    "content, message",
    [
        (b"", "cannot be read"),
        (b"not a zip file at all", "cannot be read"),
        (b"junk\n", r"cannot be read \(not a checkpoint\)"),  # torch's bare KeyError, renamed
        (b"PK\x03\x04 cut short", r"cannot be read \(truncated or damaged"),
        ([1, 2, 3], "not a cptmarl checkpoint"),
        ({"format": "other"}, "not a cptmarl checkpoint"),
        ({"format": io.CHECKPOINT_FORMAT, "version": 99, "kind": "policy"}, "upgrade cptmarl"),
        ({"format": io.CHECKPOINT_FORMAT, "version": 2, "kind": "policy"}, "incomplete"),
    ],
)
def test_bad_files_are_one_line_errors(tmp_path, content, message):
    path = tmp_path / "x.pt"
    if isinstance(content, bytes):
        path.write_bytes(content)
    else:
        torch.save(content, path)
    with pytest.raises(UserError, match=message) as err:
        io.load_checkpoint(path)
    assert str(path) in str(err.value) and "\n" not in str(err.value)


def test_missing_checkpoint_and_run_without_policies(tmp_path):
    with pytest.raises(UserError, match="does not exist"):
        io.load_checkpoint(tmp_path / "nope.pt")
    with pytest.raises(UserError, match="no checkpoints/policy_iter"):
        io.load_checkpoint(tmp_path)


def test_incompatible_checkpoint_is_one_line(run_dir, tmp_path, capsys):
    run = _copy_run(run_dir, tmp_path / "r")
    ckpt = run / CHECKPOINT
    state = io.load_checkpoint(ckpt)
    state["learner"]["actor"] = {k: v[:1] for k, v in state["learner"]["actor"].items()}
    torch.save(state, ckpt)  # same config, wrong shapes
    line = one_line_error(_resume_argv(run), capsys)
    assert str(ckpt) in line and "does not fit this run" in line
    policy = io.latest_policy(run)
    torch.save({**io.load_checkpoint(policy), "actor": state["learner"]["actor"]}, policy)
    line = one_line_error(["evaluate", str(run), "--episodes", "1"], capsys)
    assert str(policy) in line and "does not fit" in line


def test_version_1_checkpoints_still_load(run_dir, tmp_path):
    state = io.load_checkpoint(run_dir / CHECKPOINT)
    legacy = {k: v for k, v in state.items() if k not in ("format", "version", "kind")}
    legacy["buffer"]["episode_table"] = torch.zeros(2, 64, 2)  # 0.1 saved the whole table
    torch.save(legacy, tmp_path / "old.pt")
    loaded = io.load_checkpoint(tmp_path / "old.pt")
    assert loaded["kind"] == "trainer" and loaded["version"] == 1


# ------------------------------------------------------------------------ compact buffer
def _filled_buffer(capacity: int, steps: int) -> ReplayBuffer:
    S, E, N, D, A = 2, 3, 2, 4, 1
    g = torch.Generator().manual_seed(1)
    buf = ReplayBuffer(S, capacity, N, D, A)
    obs = torch.rand(S, E, N, D, generator=g)
    for t in range(steps):
        ids = torch.full((S, E), t // 2) * E + torch.arange(E)  # episodes of 2 steps
        ended = torch.full((S, E), t % 2 == 1)
        successor = torch.rand(S, E, N, D, generator=g)
        buf.add(
            obs,
            torch.rand(S, E, N, A, generator=g),
            torch.rand(S, E, N, generator=g),
            successor,
            ended,
            ended,
            ids,
            last=t == steps - 1,
        )
        buf.finish_episodes(ended, ids, torch.rand(S, E, N, generator=g))
        # an ended copy resets: its next row starts from another observation
        obs = torch.where(ended[..., None, None], torch.rand(S, E, N, D, generator=g), successor)
    return buf


@pytest.mark.parametrize("steps", [0, 3, 10, 25])  # empty, partly filled, full, wrapped
def test_buffer_state_holds_filled_rows_only_and_restores_sampling_exactly(steps, tmp_path):
    buf = _filled_buffer(capacity=30, steps=steps)
    state = buf.state_dict()
    assert state["obs"].shape[1] == buf.size == min(3 * steps, 30)
    for name, t in state.items():  # torch.save writes whole storages: none may hold more
        if isinstance(t, torch.Tensor):
            assert t.untyped_storage().nbytes() == t.numel() * t.element_size(), name
    assert state["episode_table"].shape[1] == min(30, 3 * ((steps + 1) // 2))  # slots used
    torch.save(state, tmp_path / "b.pt")
    restored = ReplayBuffer(2, 30, 2, 4, 1)
    restored.load_state_dict(torch.load(tmp_path / "b.pt", weights_only=True))
    for name in (*ReplayBuffer._FIELDS, "has_final"):  # filled rows (the rest is unread)
        assert torch.equal(
            getattr(restored, name)[:, : buf.size], getattr(buf, name)[:, : buf.size]
        )
    for name in ("episode_table", "final_obs"):  # slots used
        used = state[name].shape[1]
        assert torch.equal(getattr(restored, name)[:, :used], getattr(buf, name)[:, :used]), name
    assert (restored.pos, restored.size) == (buf.pos, buf.size)
    if buf.size:
        gens = [torch.Generator().manual_seed(s) for s in (5, 6)]
        gens2 = [torch.Generator().manual_seed(s) for s in (5, 6)]
        a, b = buf.sample(7, gens), restored.sample(7, gens2)
        for field in a.__dataclass_fields__:
            assert torch.equal(getattr(a, field), getattr(b, field)), field


def test_sample_draws_each_seeds_rows_from_its_own_generator():
    buf = _filled_buffer(capacity=30, steps=25)
    batch = buf.sample(9, [torch.Generator().manual_seed(s) for s in (5, 6)])
    for s, seed in enumerate((5, 6)):
        idx = torch.randint(buf.size, (9,), generator=torch.Generator().manual_seed(seed))
        assert torch.equal(batch.obs[s], buf.obs[s, idx])
        assert torch.equal(batch.next_obs[s], buf.rows(s, idx).next_obs[0])
        assert torch.equal(batch.terminated[s], buf.terminated[s, idx])
        slots = buf.episode_id[s, idx] % buf.capacity
        assert torch.equal(batch.episode_return[s], buf.episode_table[s, slots])


@pytest.mark.parametrize("max_rows", [1, 40, 1 << 14])  # a chunk per batch, some, one chunk
def test_sample_batches_equal_that_many_samples(max_rows):
    buf = _filled_buffer(capacity=30, steps=25)
    gens = [torch.Generator().manual_seed(s) for s in (5, 6)]
    gens2 = [torch.Generator().manual_seed(s) for s in (5, 6)]
    together = list(buf.sample_batches(7, 9, gens, max_rows=max_rows))
    one_by_one = [buf.sample(9, gens2) for _ in range(7)]
    assert len(together) == 7
    for a, b in zip(together, one_by_one, strict=True):
        for field in a.__dataclass_fields__:
            assert torch.equal(getattr(a, field), getattr(b, field)), field
            assert getattr(a, field).is_contiguous()
    for g, g2 in zip(gens, gens2, strict=True):  # the generators were left in the same state
        assert torch.equal(g.get_state(), g2.get_state())


def test_newest_obs_are_the_rows_written_last_across_the_wrap():
    S, E, N, D, A = 2, 3, 2, 4, 1
    buf = ReplayBuffer(S, 10, N, D, A)
    z = torch.zeros(S, E, dtype=torch.bool)
    for t in range(5):  # 15 rows into 10: the last two steps wrap round the end
        obs = torch.full((S, E, N, D), float(t))
        buf.add(obs, torch.zeros(S, E, N, A), torch.zeros(S, E, N), obs, z, z, z.long())
    newest = buf.newest_obs(6)
    assert newest.shape == (S, 6, N, D)
    assert newest[:, :3].eq(3.0).all() and newest[:, 3:].eq(4.0).all()
    with pytest.raises(ValueError, match="newest 11 rows of 10"):
        buf.newest_obs(11)


# ------------------------------------------------------------------------ exact resume
def _rows(path: Path) -> list[dict]:
    with open(path) as f:
        return [{k: v for k, v in r.items() if k not in TIMING} for r in csv.DictReader(f)]


def _iterations_done(metrics: Path, n_seeds: int) -> int:
    try:
        return max(0, (len(metrics.read_text().splitlines()) - 1) // n_seeds)
    except OSError:  # not written yet
        return 0


def test_kill_9_at_a_random_point_then_resume_is_exact(tmp_path):
    """A training subprocess killed with SIGKILL at a random moment resumes to the same rows."""
    iterations, seeds = 30, [0, 1]
    config = tiny(iterations=iterations, checkpoint_every=3, seeds=seeds)
    cfg_file = tmp_path / "cfg.yaml"
    from cptmarl.training import yamlio

    cfg_file.write_text(yamlio.dumps(config.to_dict()))
    run = tmp_path / "killed"
    rng = random.Random()
    kill_after, extra_s = rng.randint(1, iterations - 10), rng.uniform(0.0, 0.02)
    where = f"killed after iteration {kill_after} + {extra_s:.3f} s"
    env = {**os.environ, "PYTHONPATH": str(ROOT / "src"), "OMP_NUM_THREADS": "1"}
    cmd = [sys.executable, "-m", "cptmarl.cli", "train", "--config", str(cfg_file)]
    proc = subprocess.Popen([*cmd, "--out", str(run), "--quiet"], env=env)
    try:
        deadline = time.monotonic() + 180  # generous: a loaded machine starts torch slowly
        while _iterations_done(run / "metrics.csv", len(seeds)) < kill_after:
            assert proc.poll() is None and time.monotonic() < deadline, where
            time.sleep(0.002)
        time.sleep(extra_s)
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == -signal.SIGKILL, f"the run ended before the kill ({where})"
    assert not (run / "finished.json").exists()
    train(config, run, resume=True, progress=False)
    train(config, tmp_path / "full", progress=False)
    full, resumed = _rows(tmp_path / "full/metrics.csv"), _rows(run / "metrics.csv")
    assert len(full) == len(seeds) * iterations
    assert resumed == full, where
    assert not list((run / "checkpoints").glob(".*.tmp"))


@pytest.mark.cuda
@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")
def test_resume_on_cuda_loads_generator_states_on_the_cpu(tmp_path, monkeypatch):
    from cptmarl.training.runner import Trainer

    c = tiny(device="cuda", iterations=4, checkpoint_every=2)
    original, calls = Trainer.run_iteration, {"n": 0}

    def interrupted(self):
        calls["n"] += 1
        if calls["n"] == 3:
            raise KeyboardInterrupt
        return original(self)

    monkeypatch.setattr(Trainer, "run_iteration", interrupted)
    with pytest.raises(KeyboardInterrupt):
        train(c, tmp_path / "r", progress=False)
    monkeypatch.setattr(Trainer, "run_iteration", original)
    train(c, tmp_path / "r", resume=True, progress=False)
    assert len(_rows(tmp_path / "r/metrics.csv")) == 2 * 4
    assert io.load_checkpoint(tmp_path / "r", "cuda")["actor"]


def test_resume_removes_half_written_files_even_before_the_first_checkpoint(tmp_path):
    """A run killed while writing its first checkpoint has no last.pt, only a stale temp file."""
    config = tiny(iterations=2, checkpoint_every=2)
    run = tmp_path / "run"
    (run / "checkpoints").mkdir(parents=True)
    stale = [run / "checkpoints" / ".last.pt.abc123.tmp", run / ".metrics.csv.def456.tmp"]
    for path in stale:
        path.write_bytes(b"half")
    train(config, run, resume=True, progress=False)
    assert (run / "finished.json").exists()
    assert not any(path.exists() for path in stale)
