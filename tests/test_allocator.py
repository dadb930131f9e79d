"""training.allocator: freed activations stay in the process, so reusing them faults no page."""

import json
import os
import subprocess
import sys

import pytest

from cptmarl.training.allocator import OPT_OUT, keep_freed_memory

# Run in a fresh process: inside the suite, memory that earlier tests left fragmented, and the
# threads they left running, fault pages of their own (a CI run once counted 2560 in this window).
# RUSAGE_THREAD counts the churning thread's faults only.
_CHURN = """
import json, resource, torch
from cptmarl.training.allocator import keep_freed_memory

def churn(rounds):
    # what an update does: allocate a few activations of some megabytes, then free them all
    for _ in range(rounds):
        blocks = [torch.ones(10, 256, 256) for _ in range(6)]  # 2.6 MB each
        del blocks

kept = keep_freed_memory()
churn(5)  # the heap grows to its working size
faults = lambda: resource.getrusage(resource.RUSAGE_THREAD).ru_minflt
before = faults()
churn(20)
print(json.dumps({"kept": kept, "faults": faults() - before}))
"""


def _faults_of_churn(opt_out: bool) -> dict:
    env = dict(os.environ, OMP_NUM_THREADS="1")
    env.pop(OPT_OUT, None)
    if opt_out:
        env[OPT_OUT] = "0"
        # glibc's default threshold, held fixed: left dynamic, glibc raises it after the first
        # free and, depending on where the heap's top lies, the control faults 0 or 50000 pages
        env["MALLOC_MMAP_THRESHOLD_"] = "131072"
    done = subprocess.run(
        [sys.executable, "-c", _CHURN], env=env, capture_output=True, text=True, timeout=120
    )
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.strip().splitlines()[-1])


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's mallopt")
def test_reused_activations_fault_no_pages():
    kept = _faults_of_churn(opt_out=False)
    if not kept["kept"]:
        pytest.skip("not glibc: the thresholds cannot be set here")
    defaults = _faults_of_churn(opt_out=True)
    assert defaults["kept"] is False
    # the control: blocks mapped and unmapped, the 20 rounds of 16 MB fault about 77000 pages
    # (measured), every one given back at the end of a round and faulted in again in the next;
    # with the thresholds set, next to none (0 measured)
    assert defaults["faults"] > 20000, defaults
    assert kept["faults"] < 200, kept


def test_setting_twice_is_harmless():
    first = keep_freed_memory()
    assert keep_freed_memory() == first
