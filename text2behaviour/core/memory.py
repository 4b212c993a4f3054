"""Giving freed heap memory back to the system between the steps of a long synthesis.

A long text makes thousands of buffers of growing sizes (decoder batches sorted by length,
vocoder blocks, feature chunks). glibc keeps freed heap memory for reuse, and since each new
buffer is larger than the holes before it, the resident set grows with the text although the
live data does not. `release_memory` (glibc's malloc_trim) hands the free pages back; the TTS
calls it after each decoder batch, the vocoder after each block, the Synthesizer between its
stages. It costs well under a millisecond per call (docs/tts.md has the measured figures).
"""

from __future__ import annotations

__all__ = ["release_memory"]

_LIBC: dict = {}


def release_memory() -> bool:
    """Return free heap pages to the system (glibc malloc_trim(0)); False where the C library
    has no malloc_trim (musl, macOS), which then keeps its own policy."""
    trim = _LIBC.get("trim", ...)
    if trim is ...:
        import ctypes

        try:
            trim = ctypes.CDLL(None).malloc_trim  # the process's own C library
        except (OSError, AttributeError):
            trim = None
        _LIBC["trim"] = trim
    if trim is None:
        return False
    trim(0)
    return True
