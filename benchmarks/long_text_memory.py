"""Peak memory and time of one synthesis of a long text, stage by stage, each length in a fresh
process (the peak resident set size only grows, so a shared process would hide the figures).

    .venv/bin/python benchmarks/long_text_memory.py [--chars 6000 20000 100000] [--stages tts,speech,full]

Stages: tts (text -> mel and timings), speech (+ Griffin-Lim vocoder), full (+ gesture, no video).
The text is ordinary prose (sentences of 8-20 words with commas, numbers, a breath every few
sentences). Above the text-length limit (T2B_MAX_TEXT_CHARS, default 50 000) synthesis stops
with a one-line error before any work; the script reports that error.
"""

from __future__ import annotations

import argparse
import json
import random
import resource
import subprocess
import sys
import time

WORDS = ("the a we they river morning letter budget simple quite early house story answer light "
         "window road people tomorrow evening number question garden table walked read approved said "
         "looked thought found kept brought small large old new quiet bright").split()


def prose(n_chars: int, seed: int = 0) -> str:
    rng = random.Random(seed)
    out, size, k = [], 0, 0
    while size < n_chars:
        words = [rng.choice(WORDS) for _ in range(rng.randint(8, 20))]
        if rng.random() < 0.3:
            words.insert(rng.randint(1, len(words) - 1), f"{rng.randint(2, 999)},")
        s = " ".join(words).capitalize() + rng.choice([".", ".", "?", "!"])
        k += 1
        if k % 4 == 0:
            s = "[breath] " + s
        out.append(s)
        size += len(s) + 1
    return " ".join(out)[:n_chars].rsplit(" ", 1)[0] + "."


def child(n_chars: int, stages: str) -> dict:
    import warnings

    from text2behaviour.core.errors import T2BError
    from text2behaviour.pipeline.synthesizer import Synthesizer

    warnings.simplefilter("ignore")
    text = prose(n_chars)
    rec: dict = {"chars": len(text)}

    def peak() -> float:
        return round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1)

    s = Synthesizer.load()
    rec["loaded_mb"] = peak()
    t0 = time.perf_counter()
    try:
        out = s.tts.synthesize(text)
        rec.update(tts_s=round(time.perf_counter() - t0, 1), tts_peak_mb=peak(), audio_s=round(out.duration_s, 1),
                   frames=int(out.mel.shape[1]), tokens=len(out.tokens), finished=out.finished)
        del out
        if stages in ("speech", "full"):
            t0 = time.perf_counter()
            sp = s.speak(text)
            rec.update(speech_s=round(time.perf_counter() - t0, 1), speech_peak_mb=peak())
            if stages == "full":
                t0 = time.perf_counter()
                m = s.gesture(sp.wav, sp.sample_rate)
                rec.update(gesture_s=round(time.perf_counter() - t0, 1), full_peak_mb=peak(),
                           motion_frames=int(m.shape[1]))
    except T2BError as e:
        rec["error"] = str(e)
        rec["error_after_s"] = round(time.perf_counter() - t0, 2)
        rec["peak_mb"] = peak()
    return rec


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--chars", type=int, nargs="+", default=[6000, 20000, 100000])
    ap.add_argument("--stages", default="full", choices=["tts", "speech", "full"])
    ap.add_argument("--child", type=int, default=None, help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.child is not None:
        print(json.dumps(child(a.child, a.stages)))
        return
    for n in a.chars:
        r = subprocess.run([sys.executable, __file__, "--child", str(n), "--stages", a.stages],
                           capture_output=True, text=True)
        print(r.stdout.strip() if r.returncode == 0 else f"{n} chars: exit {r.returncode}: {r.stderr.strip()[-300:]}",
              flush=True)


if __name__ == "__main__":
    main()
