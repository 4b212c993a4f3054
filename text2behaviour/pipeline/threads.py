"""Thread and memory policy for inference: one CPU thread per process unless asked otherwise,
large buffers given back to the system when freed.

Synthesis is a chain of small operations (per-step decoder and flow updates, 1024-point FFTs)
where extra threads cost more in hand-offs than they win, and lose badly when anything else
runs on the machine (docs/performance.md). Throughput comes from processes instead
(`t2b batch --jobs N`). Commands call `use_threads` first thing; importing the package never
changes a setting.

Memory: long texts make thousands of buffers of growing sizes (decoder batches sorted by
length, vocoder blocks, feature chunks). glibc's heap keeps freed ones and, since each new
buffer is larger than the holes, the resident set grows with the text even though the live
data does not (figures in docs/tts.md). `map_large_buffers` has glibc serve every allocation of 1 MiB and more from its
own mapping, returned on free; `use_threads` and `Synthesizer.load` call it.
"""

from __future__ import annotations

import os

from text2behaviour.core.errors import InputError

__all__ = ["DEFAULT_THREADS", "use_threads", "map_large_buffers", "MMAP_THRESHOLD"]

DEFAULT_THREADS = 1
MMAP_THRESHOLD = 1 << 20  # bytes: glibc allocations of this size and more get their own mapping
_M_MMAP_THRESHOLD = -3  # mallopt parameter (malloc.h)
_MAPPED = {"done": False}
# BLAS pools read these when numpy or torch load their libraries: set them before that import.
_ENV = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


def use_threads(n: int | None = None) -> int:
    """Run this process's compute on `n` CPU threads (default DEFAULT_THREADS); returns n.

    Sets torch's intra-op threads and, where numpy is not yet imported and the user has not
    set them, the BLAS thread variables, so numpy's matrix products follow too.
    """
    n = DEFAULT_THREADS if n is None else int(n)
    if n < 1:
        raise InputError(f"--threads must be at least 1, got {n}")
    map_large_buffers()
    for var in _ENV:
        os.environ.setdefault(var, str(n))
    import torch

    torch.set_num_threads(n)
    return n


def map_large_buffers(threshold: int = MMAP_THRESHOLD) -> bool:
    """glibc only: serve allocations of `threshold` bytes and more by mmap (a fixed threshold;
    glibc's own grows up to 32 MiB as buffers are freed), so freed large buffers leave the
    resident set at once. Once per process, unless the user set MALLOC_MMAP_THRESHOLD_.
    Returns whether the setting is in force (False on other C libraries)."""
    if _MAPPED["done"]:
        return True
    if "MALLOC_MMAP_THRESHOLD_" in os.environ:
        return False
    import ctypes

    try:
        ok = bool(ctypes.CDLL(None).mallopt(_M_MMAP_THRESHOLD, int(threshold)))  # the process's own C library
    except (OSError, AttributeError):  # not glibc (musl, macOS): the allocator's own policy
        return False
    _MAPPED["done"] = ok
    return ok
