"""Benchmark scripts that must work on any machine: the GPU check without a GPU."""

from __future__ import annotations

import importlib
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest
import torch

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.skipif(torch.cuda.is_available(), reason="with a GPU the script measures it")
def test_gpu_script_without_a_gpu_writes_not_measured(tmp_path):
    out = tmp_path / "gpu.md"
    env = {**os.environ, "GPU_OUT": str(out), "PY": sys.executable}
    done = subprocess.run(
        ["bash", str(ROOT / "benchmarks" / "gpu.sh")], env=env, capture_output=True, text=True
    )
    assert done.returncode == 0, done.stderr
    text = out.read_text()
    assert "not measured" in text and "no CUDA device" in text
    assert "s per iteration" not in text  # no timing is claimed


def _benchmark(name: str):
    """The module ``benchmarks/<name>.py`` (the folder is on sys.path only while importing)."""
    sys.path.insert(0, str(ROOT / "benchmarks"))
    try:
        return importlib.import_module(name)
    finally:
        sys.path.remove(str(ROOT / "benchmarks"))


def _paper_profile():
    return _benchmark("paper_profile")


def test_time_split_of_a_runs_metrics(tmp_path):
    # 2 seeds, 1000 frames per iteration per seed: rollout = 2000 / env_steps_per_s
    walls = [30.0, 3.0, 3.0, 3.0, 3.0, 3.0, 3.5, 9.0, 3.5]  # a compile, a stall at 7
    rows = ["iteration,seed,frames,wall_s,env_steps_per_s"]
    for it, wall in enumerate(walls):
        for seed in (0, 1):
            rows.append(f"{it},{seed},{1000 * (it + 1)},{wall},4000")
    (tmp_path / "metrics.csv").write_text("\n".join(rows) + "\n")
    split = _paper_profile().time_split(tmp_path)
    assert split.rollouts_s == pytest.approx(0.5 * 9)
    # updates 29.5, 2.5 x5, 3.0, 8.5, 3.0: early rate 2.5, median 2.5
    assert split.early_updates_s == pytest.approx(2.5 * 9)
    assert split.stalls_s == pytest.approx((29.5 - 2.5) + (8.5 - 2.5))
    assert split.later_s == pytest.approx(0.5 + 0.5)
    assert split.total_s == pytest.approx(sum(walls))
    assert split.cpu_s is None  # a run from before cpu_s was recorded
    assert _paper_profile().time_split(tmp_path / "absent") is None


def test_time_split_sums_cpu_s_where_every_iteration_has_it(tmp_path):
    rows = ["iteration,seed,frames,wall_s,env_steps_per_s,cpu_s"]
    for it, (wall, cpu) in enumerate([(4.0, 3.0), (2.0, 1.5), (2.5, 2.0)]):
        for seed in (0, 1):
            rows.append(f"{it},{seed},{1000 * (it + 1)},{wall},4000,{cpu}")
    (tmp_path / "metrics.csv").write_text("\n".join(rows) + "\n")
    assert _paper_profile().time_split(tmp_path).cpu_s == pytest.approx(6.5)


def test_paper_profile_floors_file_must_hold_every_preset(tmp_path):
    floors = tmp_path / "floors.json"
    floors.write_text('{"floors": {"tag-baseline": {}}}')
    done = subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / "paper_profile.py"), "--floors", str(floors)],
        capture_output=True,
        text=True,
        env={**os.environ, "OMP_NUM_THREADS": "1"},
    )
    assert done.returncode != 0
    assert done.stderr.strip().splitlines()[-1].startswith(f"--floors {floors}: no floor for ")
    assert "Traceback" not in done.stderr


def test_interleaved_best_of_takes_the_rounds_in_turn():
    order = []
    interleaved_best_of = _benchmark("harness").interleaved_best_of
    best = interleaved_best_of([lambda: order.append("a"), lambda: order.append("b")], 2, 3)
    assert len(best) == 2 and all(0.0 <= b < 1.0 for b in best)
    # after 10 warm-up calls each: a a b b, three times
    assert order[20:] == ["a", "a", "b", "b"] * 3
    order.clear()  # one repeat count per function: rounds of like length for fast and slow
    interleaved_best_of([lambda: order.append("a"), lambda: order.append("b")], [3, 1], 2, 0)
    assert order == ["a", "a", "a", "b"] * 2
    with pytest.raises(ValueError, match="2 repeat counts for 1 functions"):
        interleaved_best_of([lambda: None], [1, 2])


def test_paired_ratio_is_the_median_of_the_rounds_ratios():
    harness = _benchmark("harness")
    rounds = harness.interleaved_rounds([lambda: None, lambda: sum(range(2000))], 5, 4)
    assert [len(r) for r in rounds] == [4, 4]
    # a slow round on both sides leaves the paired ratio alone; best / best would mix rounds
    num, den = [2.0, 20.0, 2.2, 2.4], [1.0, 10.0, 2.0, 1.0]
    assert harness.paired_ratio(num, den) == 2.0  # median of 2, 2, 1.1, 2.4
    with pytest.raises(ValueError):
        harness.paired_ratio([1.0], [1.0, 2.0])


def test_gemm_signature_groups_runs_with_the_same_matmuls():
    pp, record_matmuls = _paper_profile(), _benchmark("gemm_replay").record_matmuls
    x, y = torch.randn(3, 4), torch.randn(3, 5)
    w = torch.randn(4, 6)
    first, _ = record_matmuls(lambda: x @ w)
    again, _ = record_matmuls(lambda: torch.randn(3, 4) @ torch.randn(4, 6))
    other, _ = record_matmuls(lambda: y @ torch.randn(5, 6))
    assert pp.gemm_signature(first) == pp.gemm_signature(again)
    assert pp.gemm_signature(first) != pp.gemm_signature(other)


def test_matmul_calls_pickle_for_replays_in_other_processes():
    import pickle

    record_matmuls = _benchmark("gemm_replay").record_matmuls
    calls, _ = record_matmuls(
        lambda: torch.addmm(torch.randn(5), torch.randn(3, 4), torch.randn(4, 5))
    )
    again = pickle.loads(pickle.dumps(calls))
    assert again == calls and again[0].op is torch.ops.aten.addmm.default


def test_alone_and_busy_best_of_times_every_set_both_ways():
    gemm_replay = _benchmark("gemm_replay")
    small, _ = gemm_replay.record_matmuls(lambda: torch.randn(8, 8) @ torch.randn(8, 8))
    large, _ = gemm_replay.record_matmuls(lambda: torch.randn(96, 96) @ torch.randn(96, 96))
    # the large set first: a pass of the small one counted as set 0's would undercut it
    alone, busy = gemm_replay.alone_and_busy_best_of([large, small], 300, rounds=3, jobs=2)
    for best in (alone, busy):
        assert len(best) == 2 and 0.0 < best[1] < best[0] < 1.0
    alone, busy = gemm_replay.alone_and_busy_best_of([small], 10, rounds=2, jobs=1)
    assert busy is None and 0.0 < alone[0] < 1.0


def test_profile_beside_floors_trains_the_same_run_and_records_its_floor(tmp_path):
    import csv

    from test_checkpoints import TIMING, tiny  # tiny: a small auction run, 2 updates a turn

    from cptmarl.training.runner import train

    config = tiny(iterations=6)
    beside = _benchmark("profile_beside_floors")
    run_dir = tmp_path / "runs" / "tiny"  # where during_lines looks for the preset "tiny"
    beside.BesideTrain(rounds=2, seconds=0.05, every=2)(config, run_dir, progress=False)
    train(config, tmp_path / "plain", progress=False)

    def learned(run):  # every column but the timings
        with open(run / "metrics.csv", newline="") as f:
            rows = list(csv.DictReader(f))
        return [{k: v for k, v in r.items() if k not in TIMING} for r in rows]

    assert learned(run_dir) == learned(tmp_path / "plain")
    before, after = _paper_profile().beside_floor(run_dir)
    record = json.loads((run_dir / "matmul_floor.json").read_text())
    times = record["matmuls_per_update_s"]
    assert 0.0 < before < 1.0 and 0.0 < after < 1.0
    assert before == pytest.approx(times["before"] * 6 * 2)  # 6 iterations x 2 updates
    assert after == pytest.approx(times["after"] * 6 * 2)
    assert _paper_profile().beside_floor(tmp_path / "plain") is None
    # every 2nd iteration past the first two: iterations 3 and 5, each beside its replay
    samples = record["during"]["samples"]
    assert [s["iteration"] for s in samples] == [3, 5]
    with open(run_dir / "metrics.csv", newline="") as f:
        walls = {int(r["iteration"]): float(r["wall_s"]) for r in csv.DictReader(f)}
    assert [s["wall_s"] for s in samples] == [walls[3], walls[5]]
    during = _paper_profile().during_floor(run_dir)
    mean = (samples[0]["floor_s"] + samples[1]["floor_s"]) / 2
    assert during.samples == 2 and during.floor_s == pytest.approx(mean * 6)
    assert 0.0 < during.floor_s < 1.0 and during.paired_ratio > 0.0
    assert _paper_profile().during_floor(tmp_path / "plain") is None
    lines = _paper_profile().during_lines(["tiny", "absent"], [tmp_path])
    ratio = sum(walls.values()) / during.floor_s
    assert any(line.startswith("| tiny | 2 |") and f"{ratio:.2f}x |" in line for line in lines)
    assert any(f"({ratio:.2f}x; target <= 1.3x" in line for line in lines)


PEERS_TABLE = """\
| run | collect s/iter | train s/iter | total s/iter |
|---|---|---|---|
| benchmarl_t1_r1 | 0.5 | 1.4 | 2.0 |
| benchmarl_t2_r1 | 0.5 | 1.2 | 1.8 |
| cptmarl_t1_r1 | 0.1 | 0.4 | 0.5 |
| cptmarl_t2_r1 | 0.1 | 0.3 | 0.4 |
| cptmarl5_t1_r1 | 0.1 | 1.9 | 2.0 |
| torchrl_t1_r1 | 0.5 | 1.5 | 2.5 |
| torchrl_t1_r2 | 0.5 | 1.5 | 2.2 |
torchrl / cptmarl per iteration: 5.50x
"""


def test_peers_ratios_take_each_systems_best_round_overall_and_at_one_thread():
    peers = _benchmark("peers")
    best = peers.best_totals(PEERS_TABLE)
    assert best == {"benchmarl": 1.8, "cptmarl": 0.4, "cptmarl5": 2.0, "torchrl": 2.2}
    r = peers.ratios(best)
    assert r["torchrl"] == pytest.approx(2.2 / 0.4) and r["benchmarl"] == pytest.approx(4.5)
    assert r["torchrl x5"] == pytest.approx(5 * 2.2 / 2.0)
    one = peers.ratios(peers.best_totals(PEERS_TABLE, threads=1))
    assert one["benchmarl"] == pytest.approx(2.0 / 0.5)
    assert peers.table_rows(PEERS_TABLE).count("\n") == 8  # the script's own ratio line dropped
    assert peers.ratios({"torchrl": 1.0}) == {}  # no cptmarl row: no ratio


def test_peers_writes_a_results_file_from_a_table(tmp_path):
    table, out = tmp_path / "table.txt", tmp_path / "peers.md"
    table.write_text(PEERS_TABLE)
    cmd = [sys.executable, str(ROOT / "benchmarks" / "peers.py"), "--from-table", str(table)]
    args = ["--agents", "3", "12", "--layout", "default", "shared_pooled", "--out", str(out)]
    done = subprocess.run([*cmd, *args], capture_output=True)
    assert done.returncode == 0, done.stderr
    text = out.read_text()
    assert (
        "| 12 | `shared_pooled` | 0.400 | 2.200 | 1.800 | 5.50x / 4.50x | 5.50x / 4.50x |" in text
    )
    assert "## 3 agents, cptmarl with `critic_layout: default`" in text
    assert "the work differs" in text  # a layout other than the peers' is named as such
    assert "- one thread: benchmarl / cptmarl per iteration: **4.00x**" in text
    wrong = subprocess.run([*cmd, *args[:3], "--layout", "a", "b", "c"], capture_output=True)
    assert wrong.returncode != 0 and b"--layout" in wrong.stderr


def test_peers_wrapper_runs_the_train_command_with_the_benchmarks_options(tmp_path):
    """run.sh calls ``$CPT_PY -m cptmarl.cli train ...``; the wrapper appends peers.py's options."""
    env = {**os.environ, "CPT_REAL_PY": "echo", "CPTMARL_PEERS_ARGS": "--compile --set a=b"}
    wrapper = ROOT / "benchmarks" / "cptmarl_for_peers.sh"
    done = subprocess.run([str(wrapper), "-m", "x", "--out", "d"], env=env, capture_output=True)
    assert done.stdout.decode().split() == ["-m", "x", "--out", "d", "--compile", "--set", "a=b"]


def test_scaling_replay_part_times_every_agent_count(tmp_path):
    out = tmp_path / "scaling.md"
    cmd = [sys.executable, str(ROOT / "benchmarks" / "scaling.py"), "replay"]
    cmd += ["--replay-agents", "2", "3", "--replay-rows", "400", "--out", str(out)]
    done = subprocess.run(cmd, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    rows = [line for line in out.read_text().splitlines() if line.startswith(("| 2 |", "| 3 |"))]
    assert len(rows) == 2 and all(float(r.split("|")[2]) > 0 for r in rows)


def test_scaling_one_part_replaces_its_own_section_and_keeps_the_others():
    scaling = _benchmark("scaling")
    old = ["# title", "", "## A", "a1", "", "## B", "b1", "", "## C", "c1"]
    assert scaling.replace_section(old, ["## B", "new"]) == [
        *["# title", "", "## A", "a1", "", "## B", "new", "", "## C", "c1"]
    ]
    assert scaling.replace_section(old, ["## C", "c2"])[-2:] == ["## C", "c2"]
    assert scaling.replace_section(old, ["## D", "d"])[-3:] == ["", "## D", "d"]


def test_scaling_floors_part_reads_the_peers_table(tmp_path):
    """The floors part counts an update's FLOPs and sets them against a peers table: 8x a
    BenchMARL of 8 s per iteration gives 1 s per seed-iteration, less cptmarl's collection."""
    peers = tmp_path / "peers-scaling.md"
    peers.write_text(
        "# cptmarl vs peers\n\n## 2 agents, cptmarl with `critic_layout: default`\n\n"
        "| run | collect s/iter | train s/iter | total s/iter |\n|---|---|---|---|\n"
        "| benchmarl_t2_r1 | 1.0 | 7.0 | 8.0 |\n| cptmarl_t2_r1 | 0.1 | 0.4 | 0.5 |\n"
        "| cptmarl5_t2_r1 | 0.5 | 2.0 | 2.5 |\n"
    )
    out = tmp_path / "scaling.md"
    out.write_text("# Scaling\n\n## Other part\n\nkept\n")
    cmd = [sys.executable, str(ROOT / "benchmarks" / "scaling.py"), "floors", "--peers"]
    cmd += [str(peers), "--floor-agents", "2", "--floor-threads", "1", "--out", str(out)]
    done = subprocess.run(cmd, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    text = out.read_text()
    assert "## Other part" in text and "kept" in text
    peers_row, floor_row = (line for line in text.splitlines() if line.startswith("| 2 |"))
    assert [c.strip() for c in peers_row.split("|")[3:9]] == [
        *["0.500", "2.500", "–", "8.000", "– / 16.00x", "– / 16.00x"]
    ]
    row = floor_row.split("|")
    flops, floor, now, needs = (float(row[k]) for k in (3, 4, 5, 6))
    assert flops > 0 and floor > 0 and now == 0.5 and needs == pytest.approx(0.9)


def test_every_benchmark_is_listed_and_every_results_file_has_a_writer():
    """benchmarks/README.md names every script, and every file in results/ is written by a
    script that make bench runs or is a record the README names."""
    bench = ROOT / "benchmarks"
    readme = (bench / "README.md").read_text()
    makefile = (ROOT / "Makefile").read_text()
    libraries = {"harness", "gemm_replay", "loop_maddpg", "paper_profile_runs"}
    scripts = {p.stem for p in bench.glob("*.py")} - libraries
    assert {s for s in scripts if f"`{s}.py`" not in readme} == set()
    made = set(
        re.findall(r"benchmarks/(\w+)\.py", makefile.split("\nbench:", 1)[1].split("\n\n")[0])
    )
    assert made <= scripts
    for result in (bench / "results").iterdir():
        stem = result.name.split(".")[0]
        writer = stem.split("-")[0] if stem.startswith("peers") else stem
        assert writer in made or writer == "peers" or result.name in readme, result.name
