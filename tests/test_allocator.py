"""training.allocator: freed activations stay in the process, so reusing them faults no page."""

import resource
import sys

import pytest
import torch

from cptmarl.training.allocator import keep_freed_memory


def _minor_faults() -> int:
    return resource.getrusage(resource.RUSAGE_SELF).ru_minflt


def _churn(rounds: int = 20) -> None:
    # what an update does: allocate a few activations of some megabytes, then free them all
    for _ in range(rounds):
        blocks = [torch.ones(10, 256, 256) for _ in range(6)]  # 2.6 MB each
        del blocks


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's mallopt")
def test_reused_activations_fault_no_pages():
    if not keep_freed_memory():
        pytest.skip("not glibc: the thresholds cannot be set here")
    _churn(5)  # the heap grows to its working size (a few rounds, around what is allocated)
    before = _minor_faults()
    _churn()
    # with glibc's defaults these 20 rounds of 16 MB fault about 5000 pages (measured), every one
    # given back at the end of a round and faulted in again in the next
    assert _minor_faults() - before < 200


def test_setting_twice_is_harmless():
    first = keep_freed_memory()
    assert keep_freed_memory() == first
