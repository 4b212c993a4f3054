"""Peak memory and time of one synthesis of a long text, stage by stage, each length in a fresh
process (the peak resident set size only grows, so a shared process would hide the figures).

    .venv/bin/python benchmarks/long_text_memory.py [--chars 6000 20000 100000] [--stages tts,speech,full]

Stages: tts (text -> mel and timings), speech (+ Griffin-Lim vocoder), full (+ gesture and the
output files, as `t2b synth --no-video`: the TTS runs once). A thread samples the resident set
every 20 ms and reports the peak of each stage (stage_peak_mb) beside the process's (peak_mb).
The text is ordinary prose (sentences of 8-20 words with commas, numbers, a breath every few
sentences). Above the text-length limit (T2B_MAX_TEXT_CHARS, default 50 000) synthesis stops
with a one-line error before any work; the script reports that error.
"""

from __future__ import annotations

import argparse
import json
import os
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


class Sampler:
    """Resident set size sampled every 20 ms in a thread; the peak per named stage."""

    def __init__(self) -> None:
        import threading

        self.stage, self.peaks, self._stop = "load", {}, threading.Event()
        self._t = threading.Thread(target=self._run, daemon=True)
        self._t.start()

    @staticmethod
    def rss() -> float:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20

    def _run(self) -> None:
        while not self._stop.wait(0.02):
            self.mark()

    def mark(self) -> None:
        s, r = self.stage, self.rss()
        self.peaks[s] = max(self.peaks.get(s, 0.0), r)

    def enter(self, stage: str) -> None:
        self.mark()
        self.stage = stage
        self.mark()

    def close(self) -> dict:
        self.mark()
        self._stop.set()
        self._t.join()
        return {k: round(v, 1) for k, v in self.peaks.items()}


def child(n_chars: int, stages: str) -> dict:
    """One synthesis as `t2b synth --no-video` makes it (TTS once, vocoder, gesture, files),
    with the peak RSS of each stage (sampled) and of the process (ru_maxrss)."""
    import tempfile
    import warnings

    from text2behaviour.core.errors import T2BError
    from text2behaviour.pipeline.options import SynthesisOptions
    from text2behaviour.pipeline.synthesizer import Synthesizer

    warnings.simplefilter("ignore")
    text = prose(n_chars)
    rec: dict = {"chars": len(text)}
    mon = Sampler()

    def peak() -> float:
        return round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1)

    times: dict = {}
    last = [0.0]

    def progress(msg: str) -> None:
        stage = next((k for k in ("vocoder", "gesture", "files") if msg.startswith(k[:5])), "tts")
        if stage != mon.stage:
            now = time.perf_counter()
            times[mon.stage] = round(now - last[0], 1)
            last[0] = now
            mon.enter(stage)

    s = Synthesizer.load()
    rec["loaded_mb"] = peak()
    opts = SynthesisOptions(video=False)
    t0 = last[0] = time.perf_counter()
    try:
        mon.enter("tts")
        if stages == "tts":
            out = s.tts.synthesize(text)
            rec.update(audio_s=round(out.duration_s, 1), frames=int(out.mel.shape[1]), finished=out.finished)
        elif stages == "speech":
            rec["audio_s"] = round(s.speak(text, opts, progress=progress).duration_s, 1)
        else:
            res = s.synthesize(text, opts, progress=progress)
            rec.update(audio_s=round(res.speech.duration_s, 1), motion_frames=res.n_frames)
            progress("files")
            with tempfile.TemporaryDirectory() as d:
                res.save(d, "long")
                rec["files_mb"] = {f: round(os.path.getsize(os.path.join(d, f)) / 2**20, 1)
                                   for f in sorted(os.listdir(d))}
        times[mon.stage] = round(time.perf_counter() - last[0], 1)
    except T2BError as e:
        rec["error"] = str(e)
        rec["error_after_s"] = round(time.perf_counter() - t0, 2)
    rec.update(total_s=round(time.perf_counter() - t0, 1), stage_s=times, stage_peak_mb=mon.close(), peak_mb=peak())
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
