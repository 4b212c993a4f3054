"""End-to-end real-time factor and peak memory, stage by stage, for 10 fixed sentences; and the
cold-start time of `t2b synth`.

    .venv/bin/python benchmarks/pipeline_e2e.py [--models DIR] [--threads 2] [--vocoder griffinlim]

RTF = processing seconds / audio seconds (below 1 is faster than real time). Peak memory is the
process's maximum resident set size after each stage (it only grows).
"""

from __future__ import annotations

import argparse
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

SENTENCES = [
    "Hello, and welcome to the demonstration.",
    "So, uh, I was thinking about this the other day.",
    "The weather was fine, and we walked to the river.",
    "Um, could you pass me the salt, please?",
    "[breath] It is, you know, quite simple once you see it.",
    "She read the letter twice before answering.",
    "We should leave early tomorrow morning.",
    "The committee approved the new budget on Monday.",
    "Right, [pause=0.4] let me explain how this works.",
    "And that, uh, is the end of the story.",
]


def peak_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--models", default=None)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--vocoder", default="griffinlim")
    ap.add_argument("--no-video", action="store_true")
    a = ap.parse_args()
    import numpy as np
    import torch

    from text2behaviour.pipeline.options import SynthesisOptions
    from text2behaviour.pipeline.outputs import motion_bvhs, render_bvh, write_motion
    from text2behaviour.pipeline.synthesizer import Synthesizer

    torch.set_num_threads(a.threads)
    t0 = time.perf_counter()
    s = Synthesizer.load(a.models, vocoder=a.vocoder)
    load_s = time.perf_counter() - t0
    print(f"load: {load_s:.2f} s, peak {peak_mb():.0f} MB")
    times = {"tts": 0.0, "vocoder": 0.0, "gesture": 0.0, "bvh": 0.0, "video": 0.0}
    peaks = {}
    audio = 0.0
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp)
        for i, text in enumerate(SENTENCES):
            t = time.perf_counter()
            o = s.tts.synthesize(text)
            times["tts"] += time.perf_counter() - t
            peaks["tts"] = peak_mb()
            t = time.perf_counter()
            with torch.no_grad():
                wav = s.vocoder(torch.from_numpy(np.ascontiguousarray(o.mel))[None])[0].numpy()
            times["vocoder"] += time.perf_counter() - t
            peaks["vocoder"] = peak_mb()
            sr = s.vocoder.sample_rate
            audio += len(wav) / sr
            t = time.perf_counter()
            motions = s.gesture(wav, sr, SynthesisOptions(seed=i))
            times["gesture"] += time.perf_counter() - t
            peaks["gesture"] = peak_mb()
            t = time.perf_counter()
            bvhs = motion_bvhs(s.gesture_model, motions)
            write_motion(bvhs, out, f"u{i}")
            times["bvh"] += time.perf_counter() - t
            if not a.no_video:
                from text2behaviour.core.audio import write_wav

                w = write_wav(out / f"u{i}.wav", wav, sr)
                t = time.perf_counter()
                render_bvh(bvhs[0], out / f"u{i}.mp4", w)
                times["video"] += time.perf_counter() - t
                peaks["video"] = peak_mb()
    total = sum(times.values())
    print(f"{len(SENTENCES)} sentences, {audio:.1f} s of audio, {a.threads} threads, vocoder {s.vocoder.name}")
    for k, v in times.items():
        if k == "video" and a.no_video:
            continue
        print(f"  {k:8s} {v:7.2f} s  RTF {v / audio:.3f}  peak RSS {peaks.get(k, peak_mb()):.0f} MB")
    print(f"  total    {total:7.2f} s  RTF {total / audio:.3f}")
    # cold start: a fresh process that loads everything and writes one short utterance
    with tempfile.TemporaryDirectory() as tmp:
        exe = str(Path(sys.executable).parent / "t2b")
        cmd = [exe, "synth", "Hello.", "-o", tmp, "--no-video"] + (["--models", a.models] if a.models else [])
        t = time.perf_counter()
        subprocess.run(cmd, check=True, capture_output=True)
        print(f"cold start `t2b synth \"Hello.\" --no-video`: {time.perf_counter() - t:.2f} s")


if __name__ == "__main__":
    main()
