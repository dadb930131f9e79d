"""Runs that survive their folder's troubles: two writers, a full disk, an unwritable folder,
and `cptmarl check` telling a finished folder from a damaged one (fast; no Ray here: the
cluster, node-kill and driver-kill tests are in test_cluster.py, marked slow)."""

from __future__ import annotations

import csv
import errno
import json
import os
import shutil
import socket
import subprocess
import sys
from pathlib import Path

import pytest

from cptmarl.cli import main
from cptmarl.errors import UserError
from cptmarl.training import io as io_mod
from cptmarl.training import lock as lock_mod
from cptmarl.training.check import check_folder

TINY = {
    "base": "auction-cpt",
    "iterations": 3,
    "num_envs": 4,
    "steps_per_iteration": 1,
    "updates_per_iteration": 2,
    "batch_size": 8,
    "buffer_size": 64,
    "checkpoint_every": 1,
    "hidden": [16],
    "seeds": [0, 1],
}
TIMING = ("wall_s", "cpu_s", "env_steps_per_s", "updates_per_s")


def _rows(path: Path) -> list[dict]:
    with open(path, newline="") as f:
        return [{k: v for k, v in r.items() if k not in TIMING} for r in csv.DictReader(f)]


@pytest.fixture(scope="module")
def config_file(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("cfg") / "tiny.yaml"
    path.write_text(json.dumps(TINY))  # JSON is YAML
    return path


@pytest.fixture(scope="module")
def reference_run(tmp_path_factory, config_file) -> Path:
    """The tiny run trained undisturbed, by the CLI."""
    out = tmp_path_factory.mktemp("ref") / "run"
    assert main(["train", "--config", str(config_file), "--out", str(out), "--quiet"]) == 0
    return out


def _dead_pid() -> int:
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


def _write_lock(folder: Path, **holder) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / lock_mod.LOCK_FILE
    base = {"host": socket.gethostname(), "started": "2026-01-01T00:00:00Z", "command": "x"}
    path.write_text(json.dumps({**base, **holder}))
    return path


def _one_line(err: str) -> str:
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    return lines[0]


# --------------------------------------------------------------------------- two writers
def test_a_second_train_sweep_or_reproduce_is_refused_naming_the_holder(
    tmp_path, config_file, capsys
):
    """Each command aimed at a folder whose lock a live process (this one) holds."""
    sweep_file = Path(__file__).resolve().parents[1] / "examples" / "sweeps" / "tiny.yaml"
    commands = {
        "train": ["train", "--config", str(config_file), "--quiet"],
        "reproduce": ["reproduce", "--profile", "tiny", "--only", "fig5"],
        "sweep": ["sweep", str(sweep_file)],
    }
    if not _has_ray():
        del commands["sweep"]
    for name, argv in commands.items():
        out = tmp_path / name
        with lock_mod.folder_lock(out, command=f"cptmarl {name} (the first writer)"):
            code = main([*argv, "--out", str(out)])
            line = _one_line(capsys.readouterr().err)
            assert code == 2, name
            assert f"in use by pid {os.getpid()} on host {socket.gethostname()}" in line
            assert f"(cptmarl {name} (the first writer))" in line
            assert sorted(p.name for p in out.iterdir()) == [lock_mod.LOCK_FILE], name
        assert not (out / lock_mod.LOCK_FILE).exists()  # released on leaving the block


def _has_ray() -> bool:
    try:
        import ray  # noqa: F401
    except ImportError:
        return False
    return True


def test_a_stale_lock_is_taken_over_with_a_one_line_notice(tmp_path):
    dead = _dead_pid()
    _write_lock(tmp_path, pid=dead, command="cptmarl sweep killed.yaml")
    notices = []
    with lock_mod.folder_lock(tmp_path, command="me", notice=notices.append) as holder:
        assert holder["pid"] == os.getpid()
        assert lock_mod.read_lock(tmp_path / lock_mod.LOCK_FILE) == holder
    assert len(notices) == 1 and "\n" not in notices[0]
    assert f"stale lock {str(tmp_path / lock_mod.LOCK_FILE)!r} of pid {dead}" in notices[0]
    assert "cptmarl sweep killed.yaml" in notices[0]
    assert not (tmp_path / lock_mod.LOCK_FILE).exists()


def test_a_reused_pid_does_not_keep_a_lock_alive(tmp_path):
    """Our own pid, but recorded with another process start time: its holder is gone."""
    start = lock_mod._process_start(os.getpid())
    if start is None:
        pytest.skip("no /proc here: process start times unknown")
    _write_lock(tmp_path, pid=os.getpid(), pid_start=start - 1)
    notices = []
    with lock_mod.folder_lock(tmp_path, notice=notices.append):
        pass
    assert len(notices) == 1


def test_a_lock_from_another_host_is_refused_with_the_file_to_delete(tmp_path):
    path = _write_lock(tmp_path, pid=4711, host="node-that-died")
    with pytest.raises(UserError) as exc:
        lock_mod.acquire(tmp_path)
    text = str(exc.value)
    assert "pid 4711 on host node-that-died" in text and "\n" not in text
    assert f"delete {str(path)!r}" in text
    assert path.exists()  # never removed: that process may be alive


def test_a_live_lock_of_an_enclosing_folder_counts(tmp_path):
    inside = r"lies inside .*sweep.*in use by pid"
    with lock_mod.folder_lock(tmp_path / "sweep"), pytest.raises(UserError, match=inside):
        lock_mod.acquire(tmp_path / "sweep" / "trials" / "a")
    _write_lock(tmp_path / "old", pid=_dead_pid())  # a dead sweep's lock does not count
    with lock_mod.folder_lock(tmp_path / "old" / "trials" / "a"):
        pass


def test_only_one_of_several_processes_racing_for_a_lock_wins(tmp_path):
    script = (
        "import sys, time\n"
        "from cptmarl.errors import UserError\n"
        "from cptmarl.training.lock import acquire\n"
        "try:\n"
        "    acquire(sys.argv[1], command='racer')\n"
        "except UserError:\n"
        "    sys.exit(3)\n"
        "time.sleep(2)\n"
    )
    # a stale lock to take over makes the race harder: every racer finds it dead
    _write_lock(tmp_path, pid=_dead_pid())
    procs = [
        subprocess.Popen([sys.executable, "-c", script, str(tmp_path)], stderr=subprocess.PIPE)
        for _ in range(4)
    ]
    codes = [p.wait(timeout=60) for p in procs]
    assert sorted(codes) == [0, 3, 3, 3], codes


# --------------------------------------------------------------------------- full disk
def _fail_writes(monkeypatch, name: str, exc: OSError, after: int = 0):
    """Make the fsync of the temporary file for ``name`` fail (the first ``after`` pass)."""
    real_fsync = os.fsync
    seen = []

    def fsync(fd):
        target = os.readlink(f"/proc/self/fd/{fd}")
        if Path(target).name.startswith(f".{name}."):
            seen.append(target)
            if len(seen) > after:
                raise exc
        return real_fsync(fd)

    if not Path("/proc/self/fd").is_dir():
        pytest.skip("needs /proc/self/fd to see which file is written")
    monkeypatch.setattr(io_mod.os, "fsync", fsync)
    return seen


def _no_temporary_files(folder: Path) -> None:
    assert [p for p in folder.rglob("*.tmp")] == []


@pytest.mark.parametrize(("name", "after"), [("finished.json", 0), ("last.pt", 1)])
def test_a_full_disk_stops_in_one_line_and_resume_completes(
    tmp_path, config_file, reference_run, monkeypatch, capsys, name, after
):
    """ENOSPC when finished.json (or the second checkpoint) is written: one line naming it,
    no half-written file, then `--resume` gives the undisturbed run's metrics."""
    out = tmp_path / "run"
    seen = _fail_writes(monkeypatch, name, OSError(errno.ENOSPC, os.strerror(errno.ENOSPC)), after)
    code = main(["train", "--config", str(config_file), "--out", str(out), "--quiet"])
    line = _one_line(capsys.readouterr().err)
    assert code == 2 and seen
    where = out / "finished.json" if name == "finished.json" else out / "checkpoints" / name
    assert f"cannot write {str(where)!r}" in line
    assert "No space left on device (ENOSPC)" in line and "--resume" in line
    assert not (out / "finished.json").exists()
    _no_temporary_files(out)
    if name == "last.pt":  # the first checkpoint is still whole and loads
        assert io_mod.load_checkpoint(out / "checkpoints" / "last.pt")["iteration"] == 1
    assert not (out / lock_mod.LOCK_FILE).exists()
    report = check_folder(out)
    assert report.problems == [f"{out}: not finished (no finished.json); continue it with --resume"]

    monkeypatch.undo()  # space freed
    assert main(["train", "--config", str(config_file), "--out", str(out), "--resume"]) == 0
    assert _rows(out / "metrics.csv") == _rows(reference_run / "metrics.csv")
    assert check_folder(out).problems == []


@pytest.fixture
def small_disk(tmp_path):
    """A real 96 KiB tmpfs (the tiny run needs ~140 KB), where this machine lets us mount one
    (root on Linux); skipped elsewhere, where the injected ENOSPC above stands in for it."""
    disk = tmp_path / "disk"
    disk.mkdir()
    mount = ["mount", "-t", "tmpfs", "-o", "size=96k", "tmpfs", str(disk)]
    try:
        done = subprocess.run(mount, capture_output=True, timeout=30)
    except (OSError, subprocess.TimeoutExpired):
        pytest.skip("cannot run mount here")
    if done.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {done.stderr.decode().strip()[:80]}")
    try:
        yield disk
    finally:
        subprocess.run(["umount", str(disk)], capture_output=True, timeout=30)


def test_a_really_full_disk_then_more_space_and_resume(
    small_disk, config_file, reference_run, capsys
):
    out = small_disk / "run"
    code = main(["train", "--config", str(config_file), "--out", str(out), "--quiet"])
    line = _one_line(capsys.readouterr().err)
    assert code == 2
    assert f"cannot write '{out}/" in line and "No space left on device (ENOSPC)" in line
    assert not (out / "finished.json").exists()
    _no_temporary_files(out)
    for kept in out.rglob("*.pt"):  # whatever checkpoint is there is whole
        io_mod.load_checkpoint(kept)
    remount = ["mount", "-o", "remount,size=4m", str(small_disk)]  # space freed
    assert subprocess.run(remount, capture_output=True, timeout=30).returncode == 0
    assert main(["train", "--config", str(config_file), "--out", str(out), "--resume"]) == 0
    assert _rows(out / "metrics.csv") == _rows(reference_run / "metrics.csv")
    assert check_folder(out).problems == []

    read_only = ["mount", "-o", "remount,ro", str(small_disk)]
    assert subprocess.run(read_only, capture_output=True, timeout=30).returncode == 0
    capsys.readouterr()
    code = main(["train", "--config", str(config_file), "--out", str(small_disk / "new")])
    line = _one_line(capsys.readouterr().err)
    assert code == 2 and str(small_disk / "new") in line and "Read-only file system" in line


def test_an_unwritable_folder_stops_in_one_line(tmp_path, config_file, capsys, monkeypatch):
    out = tmp_path / "run"

    def refuse(*args, **kwargs):
        raise PermissionError(errno.EACCES, os.strerror(errno.EACCES))

    monkeypatch.setattr(io_mod.tempfile, "mkstemp", refuse)
    code = main(["train", "--config", str(config_file), "--out", str(out), "--quiet"])
    line = _one_line(capsys.readouterr().err)
    assert code == 2
    # the lock is the first file written
    assert f"cannot write {str(out / lock_mod.LOCK_FILE)!r}: Permission denied (EACCES)" in line
    assert list(out.iterdir()) == []


@pytest.mark.skipif(os.name != "posix" or os.geteuid() == 0, reason="root writes anywhere")
def test_a_read_only_folder_stops_in_one_line(tmp_path, config_file, capsys):
    out = tmp_path / "run"
    out.mkdir()
    out.chmod(0o500)
    try:
        code = main(["train", "--config", str(config_file), "--out", str(out), "--quiet"])
    finally:
        out.chmod(0o700)
    assert code == 2
    assert str(out) in _one_line(capsys.readouterr().err)


# --------------------------------------------------------------------------- cptmarl check
def test_check_passes_a_finished_run_and_names_each_problem(tmp_path, reference_run, capsys):
    assert main(["check", str(reference_run)]) == 0
    assert capsys.readouterr().out.strip() == f"run {reference_run}: ok (1 run checked)"

    bad = tmp_path / "bad"
    shutil.copytree(reference_run, bad)
    lines = (bad / "metrics.csv").read_text().splitlines()
    (bad / "metrics.csv").write_text("\n".join(lines[:-1]) + "\n")  # seed 1 lost its last row
    last = bad / "checkpoints" / "last.pt"
    last.write_bytes(last.read_bytes()[:200])  # truncated
    for p in (bad / "checkpoints").glob("policy_iter_00003.pt"):
        p.unlink()  # the newest policy is gone: the one left is older than the run
    assert main(["check", str(bad)]) == 1
    out = capsys.readouterr().out.strip().splitlines()
    assert out[-1] == f"run {bad}: 3 problem(s) in 1 run checked"
    assert out[0] == f"{bad / 'metrics.csv'}: seed 1 has 2 of 3 iterations (0..1)"
    assert out[1].startswith(f"checkpoint {str(last)!r} cannot be read (truncated or damaged")
    assert "policy_iter_00002.pt: the newest policy is at iteration 2" in out[2]


def _sweep_folder(root: Path, run: Path, needs_eval: bool = False) -> Path:
    trials = ["lam=1", "lam=2"]
    (root / "trials").mkdir(parents=True)
    for t in trials:
        shutil.copytree(run, root / "trials" / t)
    sweep = {"name": "s", "trials": [{"name": t, "params": {}} for t in trials]}
    (root / "sweep.json").write_text(json.dumps({**sweep, "needs_evaluation": needs_eval}))
    rows = "trial,status\n" + "".join(f"{t},finished\n" for t in trials)
    (root / "results.csv").write_text(rows)
    return root


def test_check_a_sweep_folder(tmp_path, reference_run):
    folder = _sweep_folder(tmp_path / "s", reference_run)
    report = check_folder(folder)
    assert (report.kind, report.runs_checked, report.problems) == ("sweep", 2, [])

    (folder / "trials" / "lam=2" / "finished.json").unlink()
    problems = check_folder(folder).problems
    assert problems == [
        f"{folder / 'trials' / 'lam=2'}: not finished (no finished.json); continue it with "
        "--resume",
        f"{folder / 'results.csv'}: trial 'lam=2' is finished there but its run is not finished "
        "(run the sweep again to rewrite the table)",
    ]
    evaluated = _sweep_folder(tmp_path / "e", reference_run, needs_eval=True)
    assert all("eval/summary.json: missing" in p for p in check_folder(evaluated).problems)


def test_check_an_unfinished_reproduction_and_a_folder_in_use(tmp_path):
    folder = tmp_path / "r"
    folder.mkdir()
    (folder / "reproduce.json").write_text(json.dumps({"profile": "tiny", "finished": False}))
    with lock_mod.folder_lock(folder, command="cptmarl reproduce --out r"):
        problems = check_folder(folder).problems
    assert problems[0].startswith(f"{folder}: in use by pid {os.getpid()}")
    assert "the reproduction has not finished" in problems[1] and len(problems) == 2
    with pytest.raises(UserError, match="not a run, sweep or reproduction folder"):
        check_folder(tmp_path / "nothing")
