"""The C heap of a recording process: large blocks come from the OS and go back to it (glibc).

glibc's malloc serves a request of at least M_MMAP_THRESHOLD bytes (128 KiB at start) with
its own mmap and unmaps it on free, but the threshold is dynamic: each free of such a block
raises it to that block's size (up to 32 MiB, mallopt(3)). A recorder frees many large
blocks: the drive blocks queued for its writer thread (~400 KB at 1 MS/s), HDF5's chunk and
deflate buffers (up to a chunk, 512 KiB, of varied compressed sizes). After the first few,
every one of them was served from the heaps of malloc's arenas instead, where their varied
sizes and lifetimes leave free holes the heaps keep: in bench/soak.py mallinfo2 showed the
arenas' size growing ~0.5 MiB per virtual minute with the memory in use flat, and RSS with
it. Setting the threshold turns the dynamic adjustment off, so those blocks keep coming from
mmap and return to the OS whole when freed; the heaps hold only the small ones.

Its price, measured (session 6, 5 paired rounds at load ~5, 5 more at load 1-3): every such
block is a fresh mapping, paid in page faults. Recording compressed (bench_recording's 1 MS/s
drive and 100 kS/s sensor, unpaced), HDF5's per-chunk filter buffers make ~8,000 more minor
faults per second recorded, and the writer's CPU rises by a median x1.14 (load ~5) to x1.34
(load 1-3): 7 to 28 ms per second recorded; uncompressed, no difference. A threshold fixed
above those buffers instead (640 KiB: faults -60 %) put bench/soak.py's RSS trend back at
+0.61 MiB per virtual minute (+0.05 with this one), so the cost is that of the flat memory.
"""

from __future__ import annotations

import ctypes
import os
import platform

M_MMAP_THRESHOLD = -3  # glibc's <malloc.h>
MMAP_THRESHOLD_BYTES = 128 * 2**10  # glibc's own initial threshold, kept fixed
ENV = "MALLOC_MMAP_THRESHOLD_"  # glibc's tunable: one set by the user is left alone

_done = False


def large_blocks_from_the_os() -> bool:
    """Fix glibc's mmap threshold for this process (once; a process-wide setting, harmless
    to others: it is glibc's initial value). True if it is fixed now, False elsewhere (not
    glibc, or no mallopt)."""
    global _done
    if _done:
        return True
    if platform.system() != "Linux" or platform.libc_ver()[0] != "glibc":
        return False
    if os.environ.get(ENV) or "mmap_threshold" in os.environ.get("GLIBC_TUNABLES", ""):
        _done = True  # set at start-up: glibc's adjustment is off already
        return True
    try:
        mallopt = ctypes.CDLL(None).mallopt
    except (OSError, AttributeError):
        return False
    mallopt.argtypes, mallopt.restype = (ctypes.c_int, ctypes.c_int), ctypes.c_int
    _done = mallopt(M_MMAP_THRESHOLD, MMAP_THRESHOLD_BYTES) == 1
    return _done
