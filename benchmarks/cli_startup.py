"""Median wall time of 10 runs of `t2b --help` (target: under 0.5 s on 2 cores)."""

import shutil
import statistics
import subprocess
import sys
import time
from pathlib import Path


def main(runs: int = 10) -> None:
    exe = shutil.which("t2b") or str(Path(sys.executable).parent / "t2b")
    times = []
    for _ in range(runs + 1):
        t0 = time.perf_counter()
        subprocess.run([exe, "--help"], check=True, capture_output=True)
        times.append(time.perf_counter() - t0)
    times = times[1:]  # first run warms the file cache
    print(f"t2b --help: median {statistics.median(times):.3f} s, min {min(times):.3f} s, max {max(times):.3f} s "
          f"over {runs} runs")


if __name__ == "__main__":
    main()
