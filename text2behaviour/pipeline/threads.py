"""Thread policy for inference: one CPU thread per process unless asked otherwise.

Synthesis is a chain of small operations (per-step decoder and flow updates, 1024-point FFTs)
where extra threads cost more in hand-offs than they win, and lose badly when anything else
runs on the machine (docs/performance.md). Throughput comes from processes instead
(`t2b batch --jobs N`). Commands call `use_threads` first thing; importing the package never
changes a setting.
"""

from __future__ import annotations

import os

from text2behaviour.core.errors import InputError

__all__ = ["DEFAULT_THREADS", "use_threads"]

DEFAULT_THREADS = 1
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
    for var in _ENV:
        os.environ.setdefault(var, str(n))
    import torch

    torch.set_num_threads(n)
    return n
