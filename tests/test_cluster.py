"""Sweeps and `reproduce --backend ray` that survive the cluster failing under them (slow: Ray).

- a worker node of a simulated cluster (``ray.cluster_utils.Cluster``: a head and two worker
  nodes, each its own raylet with its own CPUs) dies while trials run on it;
- the driver (`cptmarl sweep`, `cptmarl reproduce --backend ray`) is killed with SIGKILL;
- the disk fills while the sweep writes its results table.

Each time the command (or its rerun with ``--resume``) finishes with every trial's metrics equal,
byte for byte in metrics.csv apart from its timing columns, to an undisturbed run's: training on
the CPU with one thread is deterministic (test_checkpoints shows a resumed run equals an
uninterrupted one), so nothing less than equality is accepted. And no trial that had
checkpoints is trained from scratch again: the rows up to its last checkpoint keep their
original wall times after the resume.

Run with ``make test-slow`` (``pytest -m slow``); CPU is scarce, so they are not in the
default suite. Measured on 2 cores: 20 s (full disk) to 100 s (the reproduction), 4.5 min
for all four, when quiet; 80 s to 450 s, 17 min, while other suites ran beside them.
"""

from __future__ import annotations

import contextlib
import csv
import errno
import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow
ray = pytest.importorskip("ray")

from cptmarl.errors import UserError  # noqa: E402
from cptmarl.training import io as io_mod  # noqa: E402
from cptmarl.training.check import check_folder  # noqa: E402
from cptmarl.training.lock import LOCK_FILE  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
CPTMARL = Path(sys.executable).parent / "cptmarl"
TIMING = ("wall_s", "cpu_s", "env_steps_per_s", "updates_per_s")


def _sweep_file(path: Path, iterations: int, grid: dict, updates: int = 10) -> Path:
    sweep = {
        "name": path.stem,
        "base": {
            "base": "auction-cpt",
            "iterations": iterations,
            "num_envs": 4,
            "steps_per_iteration": 1,
            "updates_per_iteration": updates,
            "batch_size": 8,
            "buffer_size": 64,
            "checkpoint_every": 1,
            "hidden": [16],
        },
        "seeds": [0, 1],
        "grid": grid,
        "metrics": ["reward/mean"],
        "retries": 2,
    }
    path.write_text(json.dumps(sweep))  # JSON is YAML
    return path


def _rows(path: Path, timing: bool = False) -> list[dict]:
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    return rows if timing else [{k: v for k, v in r.items() if k not in TIMING} for r in rows]


def _reference(mapping: dict, out: Path) -> list[dict]:
    """The run trained undisturbed, in this process (one thread: deterministic)."""
    from cptmarl.training.config import load_config
    from cptmarl.training.runner import train

    train(load_config(mapping), out, progress=False)
    return _rows(out / "metrics.csv")


def _checkpointed(run_dir: Path) -> int:
    """The last iteration whose checkpoints are on disk (policy written after last.pt)."""
    its = [int(p.stem.rsplit("_", 1)[1]) for p in run_dir.glob("checkpoints/policy_iter_*.pt")]
    return max(its, default=0)


def _snapshot(runs: Path) -> dict[str, dict]:
    """Per run: finished?, the metrics rows (with timing) up to its last checkpoint, mtime."""
    out = {}
    for run in sorted(p for p in runs.iterdir() if p.is_dir()):
        done = (run / "finished.json").exists()
        upto = _checkpointed(run)
        rows = _rows(run / "metrics.csv", timing=True) if (run / "metrics.csv").exists() else []
        out[run.name] = {
            "finished": done,
            "upto": upto,
            # iterations count from 0: checkpoint k holds iterations 0..k-1
            "rows": [r for r in rows if int(r["iteration"]) < upto],
            "mtime": (run / "finished.json").stat().st_mtime_ns if done else None,
        }
    return out


def _assert_resumed_not_retrained(before: dict, runs: Path) -> None:
    for name, snap in before.items():
        run = runs / name
        if snap["finished"]:  # kept as it was: never launched again
            assert (run / "finished.json").stat().st_mtime_ns == snap["mtime"], name
        elif snap["upto"] > 0:  # continued from its checkpoint: old rows, old wall times
            rows = _rows(run / "metrics.csv", timing=True)
            kept = [r for r in rows if int(r["iteration"]) < snap["upto"]]
            assert kept == snap["rows"], f"{name} was trained again from scratch"


def _wait_for(condition, timeout: float, what: str, proc=None) -> None:
    t0 = time.monotonic()
    while not condition():
        if proc is not None and proc.poll() is not None:
            pytest.fail(f"the command ended (code {proc.returncode}) before {what}")
        if time.monotonic() - t0 > timeout:
            pytest.fail(f"timed out after {timeout:.0f} s waiting for {what}")
        time.sleep(0.1)


def _session_pids(sid: int) -> list[int]:
    """Live (not zombie) processes of the session ``sid``: the killed driver's Ray."""
    pids = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            text = stat.read_text()
        except OSError:
            continue
        fields = text[text.rindex(")") + 2 :].split()
        if int(fields[3]) == sid and fields[0] != "Z":
            pids.append(int(stat.parent.name))
    return pids


def _trainers_of(sid: int) -> list[int]:
    out = []
    for pid in _session_pids(sid):
        try:
            cmd = Path(f"/proc/{pid}/cmdline").read_bytes()
        except OSError:
            continue
        if b"ImplicitFunc" in cmd or b"_trainable" in cmd:
            out.append(pid)
    return out


def _kill_driver_mid_run(
    argv: list[str], runs: Path, ready, timeout: float = 400, with_trials: bool = False
):
    """Start ``argv`` in its own session, SIGKILL the driver once ``ready(runs)``; wait until
    its Ray's trial processes are gone (Ray reaps them when the driver dies, within seconds).
    ``with_trials``: SIGKILL the trial processes right after the driver, as Ray would a
    moment later, so that no run can finish in between (runs of 20 fast iterations). Returns
    the runs' snapshot once nothing writes any more."""
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    proc = subprocess.Popen(
        argv, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, start_new_session=True
    )
    try:
        _wait_for(lambda: runs.is_dir() and ready(runs), timeout, "runs in progress", proc)
        os.kill(proc.pid, signal.SIGKILL)
        if with_trials:
            for pid in _trainers_of(proc.pid):
                with contextlib.suppress(ProcessLookupError):
                    os.kill(pid, signal.SIGKILL)
        proc.wait()
        _wait_for(lambda: not _trainers_of(proc.pid), 60, "the killed driver's trials to end")
        return _snapshot(runs)
    finally:
        for pid in _session_pids(proc.pid):  # what is left of that Ray: our processes only
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGKILL)


def _some_done_some_midway(runs: Path) -> bool:
    """A run finished and another between its 2nd and 10th checkpoint (of 30: far enough from
    its end that it cannot finish in the seconds its worker outlives the killed driver)."""
    dirs = [r for r in runs.iterdir() if r.is_dir()]
    done = [r for r in dirs if (r / "finished.json").exists()]
    midway = [r for r in dirs if r not in done and 2 <= _checkpointed(r) <= 10]
    return bool(done) and bool(midway)


# --------------------------------------------------------------------------- driver killed
def test_a_killed_sweep_driver_resumes_to_the_undisturbed_results(tmp_path):
    from cptmarl.sweeps.spec import load_sweep

    grid = {"agents[0].lam": [1.0, 2.25], "agents[0].gamma": [0.61, 1.0]}
    file = _sweep_file(tmp_path / "kill.yaml", iterations=30, grid=grid)
    out = tmp_path / "sweep"
    argv = [str(CPTMARL), "sweep", str(file), "--out", str(out), "--num-cpus", "2"]
    before = _kill_driver_mid_run(argv, out / "trials", _some_done_some_midway)
    assert (out / LOCK_FILE).exists()  # the dead driver's, left behind
    assert any(s["finished"] for s in before.values())
    assert any(not s["finished"] and s["upto"] >= 2 for s in before.values())

    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    again = subprocess.run([*argv, "--resume"], env=env, capture_output=True, text=True)
    assert again.returncode == 0, again.stdout + again.stderr
    assert "taking over the stale lock" in again.stderr
    assert "4 of 4 trials finished" in again.stdout
    _assert_resumed_not_retrained(before, out / "trials")
    for trial in load_sweep(file).trials:
        got = _rows(out / "trials" / trial.name / "metrics.csv")
        assert got == _reference(trial.mapping, tmp_path / "ref" / trial.name), trial.name
    assert check_folder(out).problems == []
    assert not (out / LOCK_FILE).exists()


def test_a_killed_reproduce_ray_driver_resumes_to_the_undisturbed_results(tmp_path):
    """`reproduce --profile quick --only fig5 --backend ray`, killed once a run finished and
    another has its iteration-10 checkpoint; the resumed one's findings.json equals that of an
    undisturbed reproduction on the local backend, byte for byte."""
    from cptmarl.reproduction.reproduce import reproduce

    out = tmp_path / "repro"
    base = [str(CPTMARL), "reproduce", "--profile", "quick", "--only", "fig5", "--out", str(out)]
    argv = [*base, "--backend", "ray", "--jobs", "2"]

    def ready(runs: Path) -> bool:
        dirs = [r for r in runs.iterdir() if r.is_dir()]
        done = [r for r in dirs if (r / "finished.json").exists()]
        midway = [r for r in dirs if r not in done and _checkpointed(r) >= 10]
        return bool(done) and bool(midway)

    before = _kill_driver_mid_run(argv, out / "runs", ready, timeout=500, with_trials=True)
    manifest = json.loads((out / "reproduce.json").read_text())
    assert manifest["finished"] is False
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    again = subprocess.run([*argv, "--resume"], env=env, capture_output=True, text=True)
    assert again.returncode == 0, again.stdout + again.stderr
    assert "taking over the stale lock" in again.stderr
    _assert_resumed_not_retrained(before, out / "runs")
    assert json.loads((out / "reproduce.json").read_text())["finished"] is True
    assert check_folder(out).problems == []

    ref = tmp_path / "undisturbed"
    reproduce(ref, profile="quick", only="fig5", jobs=1, log=lambda s: None)
    for run in sorted((ref / "runs").iterdir()):
        assert _rows(out / "runs" / run.name / "metrics.csv") == _rows(run / "metrics.csv")
    assert (out / "findings.json").read_bytes() == (ref / "findings.json").read_bytes()


# --------------------------------------------------------------------------- full disk
@pytest.fixture
def local_ray():
    from ray import cloudpickle

    cloudpickle.register_pickle_by_value(sys.modules[__name__])
    os.environ.setdefault("TUNE_DISABLE_AUTO_CALLBACK_LOGGERS", "1")
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, logging_level="ERROR")
    yield ray
    ray.shutdown()


def test_a_full_disk_at_the_results_table_then_resume(local_ray, tmp_path, monkeypatch):
    from cptmarl.sweeps.run import run_sweep
    from cptmarl.sweeps.spec import load_sweep

    spec = load_sweep(ROOT / "examples" / "sweeps" / "tiny.yaml")
    out = tmp_path / "sweep"
    real_fsync = os.fsync

    def full(fd):
        if Path(os.readlink(f"/proc/self/fd/{fd}")).name.startswith(".results.csv."):
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return real_fsync(fd)

    monkeypatch.setattr(io_mod.os, "fsync", full)
    with pytest.raises(UserError) as exc:
        run_sweep(spec, out, log=lambda s: None)
    text = str(exc.value)
    assert f"cannot write {str(out / 'results.csv')!r}: No space left on device" in text
    assert "\n" not in text
    assert not (out / "results.csv").exists() and not list(out.rglob("*.tmp"))
    assert all((out / "trials" / t.name / "finished.json").exists() for t in spec.trials)
    assert not (out / LOCK_FILE).exists()
    monkeypatch.undo()
    again = run_sweep(spec, out, log=lambda s: None, resume=True)
    assert again.launched == []  # nothing trained again: only the table was missing
    assert len(_rows(out / "results.csv")) == len(spec.trials)
    assert check_folder(out).problems == []


# --------------------------------------------------------------------------- node killed
def recording_train(config, run_dir, resume=False, record_dir=None):
    """The runner's train, recording which node and process ran each attempt of a trial."""
    import ray as ray_

    from cptmarl.training import runner

    run_dir = Path(run_dir)
    record = Path(record_dir) / f"{run_dir.name}.jsonl"
    entry = {
        "node": ray_.get_runtime_context().get_node_id(),
        "pid": os.getpid(),
        "resume": resume,
        "checkpointed": _checkpointed(run_dir),
    }
    with open(record, "a") as f:
        f.write(json.dumps(entry) + "\n")
    return runner.train(config, run_dir, resume=resume, progress=False)


def _attempts(records: Path, name: str) -> list[dict]:
    path = records / f"{name}.jsonl"
    if not path.exists():
        return []
    return [json.loads(line) for line in path.read_text().splitlines()]


def test_a_worker_node_dies_mid_sweep_and_its_trials_resume_elsewhere(tmp_path):
    """Head (no CPUs) + two 1-CPU worker nodes, 6 trials; the node of a trial that has
    checkpoints is killed; the sweep finishes, that trial resumed on the other node from its
    checkpoint, and every trial's metrics equal an undisturbed run's."""
    import functools

    from ray import cloudpickle
    from ray.cluster_utils import Cluster

    from cptmarl.sweeps.run import run_sweep
    from cptmarl.sweeps.spec import load_sweep

    grid = {"agents[0].lam": [1.0, 2.25, 4.0], "agents[0].gamma": [0.61, 1.0]}
    spec = load_sweep(_sweep_file(tmp_path / "cluster.yaml", iterations=12, grid=grid))
    assert len(spec.trials) == 6
    out, records = tmp_path / "sweep", tmp_path / "records"
    records.mkdir()
    cloudpickle.register_pickle_by_value(sys.modules[__name__])
    os.environ.setdefault("TUNE_DISABLE_AUTO_CALLBACK_LOGGERS", "1")
    cluster = Cluster(initialize_head=True, connect=True, head_node_args={"num_cpus": 0})
    workers = [cluster.add_node(num_cpus=1, resources={f"worker_{i}": 1}) for i in range(2)]
    cluster.wait_for_nodes()
    killed: dict = {}

    def kill_a_busy_node():
        def victim():
            for t in spec.trials:
                run = out / "trials" / t.name
                tries = _attempts(records, t.name)
                if tries and not (run / "finished.json").exists() and _checkpointed(run) >= 2:
                    return t.name, tries[-1]["node"]
            return None

        t0 = time.monotonic()
        while (found := victim()) is None:
            if time.monotonic() - t0 > 400:
                return
            time.sleep(0.1)
        name, node_id = found
        node = next(w for w in workers if w.node_id == node_id)
        killed.update(trial=name, node=node_id, checkpointed=_checkpointed(out / "trials" / name))
        killed["rows"] = [
            r
            for r in _rows(out / "trials" / name / "metrics.csv", timing=True)
            if int(r["iteration"]) < killed["checkpointed"]
        ]
        cluster.remove_node(node, allow_graceful=False)

    killer = threading.Thread(target=kill_a_busy_node, daemon=True)
    try:
        killer.start()
        train_fn = functools.partial(recording_train, record_dir=str(records))
        result = run_sweep(spec, out, retries=2, train_fn=train_fn, log=lambda s: None)
        killer.join(timeout=5)
    finally:
        ray.shutdown()
        cluster.shutdown()

    assert killed, "no trial was caught running with checkpoints"
    assert [r.status for r in result.results] == ["finished"] * 6, [
        (r.name, r.error) for r in result.results
    ]
    tries = _attempts(records, killed["trial"])
    assert len(tries) >= 2 and tries[0]["node"] == killed["node"]
    assert tries[-1]["node"] != killed["node"] and tries[-1]["resume"]
    assert tries[-1]["checkpointed"] >= killed["checkpointed"]  # it went on from there
    kept = _rows(out / "trials" / killed["trial"] / "metrics.csv", timing=True)
    assert [r for r in kept if int(r["iteration"]) < killed["checkpointed"]] == killed["rows"]
    for t in spec.trials:
        got = _rows(out / "trials" / t.name / "metrics.csv")
        assert got == _reference(t.mapping, tmp_path / "ref" / t.name), t.name
    assert check_folder(out).problems == []
