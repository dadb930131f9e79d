"""Benchmark scripts that must work on any machine: the GPU check without a GPU."""

from __future__ import annotations

import os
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
