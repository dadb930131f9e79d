"""Keep the C heap's freed memory in the process (glibc), so that updates do not page-fault.

Why: an update allocates and frees the same few-megabyte activations every step. glibc's
defaults give such blocks back to the kernel (a block above the mmap threshold is unmapped
when freed; free memory at the top of the heap is trimmed), and every reuse then faults its
pages in again and zeroes them. In the paper profile's theory-br-cpt (10 stacked seeds, 256
rows, 256 units) that was 1500-3000 minor page faults per update on a 2-core VM, and the
faulted pages slowed the kernels that first touched them (the ReLUs twofold). With the
thresholds below an update faults no page once the heap has grown to its working size, and
with two runs side by side theory-br-cpt's iterations took 1/1.10 as long
(``benchmarks/results/allocator.md``).

The cost: memory a run has freed stays in its process (its resident size is its peak) until
the process ends. ``CPTMARL_KEEP_FREED_MEMORY=0`` in the environment keeps glibc's defaults.
"""

from __future__ import annotations

import ctypes
import os
import sys

# mallopt parameters (malloc.h)
_M_TRIM_THRESHOLD = -1
_M_MMAP_THRESHOLD = -3
#: blocks up to this size come from the heap, not from a mapping of their own (glibc's
#: largest allowed value on 64-bit systems); bigger ones (a replay buffer) are still mapped
MMAP_THRESHOLD = 32 << 20
#: free memory at the top of the heap is given back only beyond this
TRIM_THRESHOLD = 1 << 30

#: set to "0" to keep glibc's defaults
OPT_OUT = "CPTMARL_KEEP_FREED_MEMORY"
_done = False


def keep_freed_memory() -> bool:
    """Set the thresholds once per process; True where they are in force (glibc on Linux),
    False elsewhere (other C libraries, other systems, ``CPTMARL_KEEP_FREED_MEMORY=0``), where
    nothing changes."""
    global _done
    if _done:
        return True
    if os.environ.get(OPT_OUT) == "0" or not sys.platform.startswith("linux"):
        return False
    try:
        mallopt = ctypes.CDLL(None).mallopt
    except (OSError, AttributeError):
        return False
    mallopt.argtypes, mallopt.restype = (ctypes.c_int, ctypes.c_int), ctypes.c_int
    # mallopt returns 1 on success; musl's stub returns 0 and changes nothing
    _done = mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD) == 1
    _done = _done and mallopt(_M_TRIM_THRESHOLD, TRIM_THRESHOLD) == 1
    return _done
