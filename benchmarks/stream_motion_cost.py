"""Does a long motion stream stay cheap? CPU time of MotionStream.generate per call as the take
grows, and the audio it holds (gesture/stream.py: each call analyses only the audio near its new
frames; before, every call analysed the whole prefix, so the cost per call grew with the take).

    nice -n 10 env OMP_NUM_THREADS=1 .venv/bin/python benchmarks/stream_motion_cost.py [--minutes 5] [--piece-s 0.5]

The take is the demo corpus's recordings end to end (data/demo/speech/wavs, built by
`bash recipes/demo/build.sh speech`), repeated to --minutes, streamed in --piece-s pieces into the
shipped gesture model with its speech timing, on one thread.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--minutes", type=float, default=5.0)
    ap.add_argument("--piece-s", type=float, default=0.5)
    ap.add_argument("--speech", type=Path, default=ROOT / "data/demo/speech/wavs")
    a = ap.parse_args()
    from text2behaviour.pipeline.threads import use_threads

    use_threads(1)
    import numpy as np

    from text2behaviour.core.audio import read_audio, resample
    from text2behaviour.gesture.inference import GestureModel
    from text2behaviour.gesture.stream import MotionStream

    wavs = sorted(a.speech.glob("*.wav"))
    if not wavs:
        sys.exit(f"error: no wavs in {a.speech} (bash recipes/demo/build.sh speech)")
    sr = 22050
    take, total, i = [], 0, 0
    while total < a.minutes * 60 * sr:
        w, s = read_audio(wavs[i % len(wavs)])
        w = resample(w, s, sr)
        take.append(w)
        total += len(w)
        i += 1
    wav = np.concatenate(take)[: int(a.minutes * 60 * sr)]
    g = GestureModel.from_artifact(ROOT / "text2behaviour/assets/models/gesture-demo.safetensors")
    ms = MotionStream(g, sr, seed=0)
    step = int(a.piece_s * sr)
    rows = []  # (audio s at the call, cpu s, audio held s)
    for s0 in range(0, len(wav), step):
        ms.add_audio(wav[s0 : s0 + step])
        t0 = time.process_time()
        ms.generate()
        rows.append(((s0 + step) / sr, time.process_time() - t0, getattr(ms, "kept_s", ms.audio_s)))  # (before: all)
    ms.generate(final=True)
    first = [c for t, c, _ in rows if t <= 60]
    last = [c for t, c, _ in rows if t > rows[-1][0] - 60]
    print(f"{a.minutes:g} min take in {a.piece_s:g} s pieces, {len(rows)} calls: CPU per call "
          f"{1e3 * np.mean(first):.1f} ms in the first minute, {1e3 * np.mean(last):.1f} ms in the last; "
          f"audio held at most {max(k for *_, k in rows):.2f} s; real-time factor "
          f"{sum(c for _, c, _ in rows) / rows[-1][0]:.4f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
