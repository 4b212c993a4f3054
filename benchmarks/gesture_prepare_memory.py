"""Peak memory of `prepare gesture` on a corpus and on one ten times larger (must not grow tenfold).

Each size runs in a fresh subprocess; peak RSS from getrusage (MiB). The synthetic corpus is
the test corpus (2 clips of 4 s at 40 fps) scaled by the number of clips.

    .venv/bin/python benchmarks/gesture_prepare_memory.py
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
from pathlib import Path

CHILD = r"""
import json, resource, sys, time
from pathlib import Path
from text2behaviour.gesture.control import _mel_basis, ControlConfig
from text2behaviour.gesture.data import prepare_gesture
_mel_basis(ControlConfig())  # import librosa before measuring the baseline
base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
t0 = time.perf_counter()
prepare_gesture(Path(sys.argv[1]), Path(sys.argv[2]))
el = time.perf_counter() - t0
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
print(json.dumps({"base_mib": base / 1024, "peak_mib": peak / 1024, "seconds": el}))
"""


def run(n_clips: int, seconds: float, root: Path) -> dict:
    from text2behaviour.gesture.synthetic import synthetic_corpus

    c = root / f"corpus{n_clips}"
    synthetic_corpus(c, n_clips=n_clips, seconds=seconds, fps=40.0)
    out = subprocess.run([sys.executable, "-c", CHILD, str(c), str(root / f"prep{n_clips}")],
                         capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    root = Path(tempfile.mkdtemp(prefix="t2b-prep-mem-"))
    small = run(2, 4.0, root)
    big = run(20, 4.0, root)
    for name, r in (("1x (2 clips x 4 s)", small), ("10x (20 clips x 4 s)", big)):
        print(f"prepare {name}: peak RSS {r['peak_mib']:.0f} MiB (after imports {r['base_mib']:.0f} MiB), "
              f"growth during prepare {r['peak_mib'] - r['base_mib']:.1f} MiB, {r['seconds']:.2f} s")
    print(f"peak ratio 10x / 1x: {big['peak_mib'] / small['peak_mib']:.3f}")


if __name__ == "__main__":
    main()
