"""Thread policy for inference: one CPU thread per process unless asked otherwise.

Synthesis is a chain of small operations (per-step decoder and flow updates, 1024-point FFTs)
where extra threads cost more in hand-offs than they win, and lose badly when anything else
runs on the machine (docs/performance.md). Throughput comes from processes instead
(`t2b batch --jobs N`). Commands call `use_threads` first thing; importing the package never
changes a setting.
"""

from __future__ import annotations

import importlib.abc
import os
import sys

from text2behaviour.core.errors import InputError

__all__ = ["DEFAULT_THREADS", "use_threads"]

DEFAULT_THREADS = 1
# BLAS pools read these when numpy or torch load their libraries: set them before that import.
_ENV = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


def use_threads(n: int | None = None) -> int:
    """Run this process's compute on `n` CPU threads (default DEFAULT_THREADS); returns n.

    Sets torch's intra-op threads and, where numpy is not yet imported and the user has not
    set them, the BLAS thread variables, so numpy's matrix products follow too. Torch is not
    imported for this (the default inference path runs without it): when it is not loaded
    yet, its thread count is set right after it is first imported.
    """
    n = DEFAULT_THREADS if n is None else int(n)
    if n < 1:
        raise InputError(f"--threads must be at least 1, got {n}")
    for var in _ENV:
        os.environ.setdefault(var, str(n))
    if "torch" in sys.modules:
        sys.modules["torch"].set_num_threads(n)
    else:
        _TorchThreads.install(n)
    return n


class _TorchThreads(importlib.abc.MetaPathFinder):
    """Import hook: calls torch.set_num_threads(n) once `import torch` has run, then removes itself."""

    def __init__(self, n: int) -> None:
        self.n = n

    @classmethod
    def install(cls, n: int) -> None:
        sys.meta_path[:] = [f for f in sys.meta_path if not isinstance(f, cls)]
        sys.meta_path.insert(0, cls(n))

    def find_spec(self, name, path=None, target=None):
        if name != "torch":
            return None
        sys.meta_path.remove(self)
        from importlib.util import find_spec

        spec = find_spec(name)
        if spec is not None and spec.loader is not None:
            run, n = spec.loader.exec_module, self.n

            def exec_module(module):
                run(module)
                module.set_num_threads(n)

            spec.loader.exec_module = exec_module
        return spec
