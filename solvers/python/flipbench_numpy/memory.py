"""Keep freed NumPy temporaries in the process heap (glibc only).

Every stage allocates (8, N) temporaries of a few MB. glibc serves blocks
above its mmap threshold with fresh mmap'd pages and unmaps them on free, so
each new temporary page-faults all over again. On the 2-core development VM
that made building a 120k-particle stencil 2-5x slower (15-40 ms instead of
3-15 ms). Raising M_MMAP_THRESHOLD and M_TRIM_THRESHOLD makes glibc reuse the
freed heap instead. The setting is process-wide (memory stays reserved for
reuse instead of going back to the OS), idempotent, and a no-op elsewhere.
"""

from __future__ import annotations

import ctypes
import ctypes.util

M_TRIM_THRESHOLD, M_MMAP_THRESHOLD = -1, -3
THRESHOLDS = (1 << 30, 32 << 20)  # glibc may cap the mmap threshold at 32 MiB

_done = False


def keep_freed_memory() -> bool:
    """Ask glibc to keep large freed blocks for reuse; True if it agreed."""
    global _done
    if _done:
        return True
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        mallopt = libc.mallopt
    except (OSError, AttributeError):
        return False
    for threshold in THRESHOLDS:
        if mallopt(M_MMAP_THRESHOLD, threshold) == 1:
            mallopt(M_TRIM_THRESHOLD, threshold)
            _done = True
            return True
    return False
