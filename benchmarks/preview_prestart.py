"""What the mp4 preview adds to one synthesis, with ffmpeg started when the synthesis starts
(pipeline/preview.py, what t2b synth and batch do) and with the render started after it (the
usual render_stick_figure), against no video: `Synthesizer.synthesize` + `write_outputs` in
one warm process on the default models, one thread, the three interleaved per text; and the
same for gesture on a recording (t2b gesture's per-recording job, on the sentence's speech
written as a wav).

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/preview_prestart.py [--reps 7] [--models DIR]
"""

from __future__ import annotations

import argparse
import contextlib
import statistics
import sys
import tempfile
import time
from pathlib import Path
from unittest import mock

sys.path.insert(0, str(Path(__file__).parent))
from _common import machine, summary  # noqa: E402

TEXTS = {"sentence": "Hello there, how are you doing today? I hope you are well.", "word": "Hello."}
MODES = ("render after", "ffmpeg beside", "no video")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--reps", type=int, default=7)
    ap.add_argument("--models", default=None)
    a = ap.parse_args()
    from text2behaviour.core.audio import write_wav
    from text2behaviour.pipeline import preview
    from text2behaviour.pipeline.gesture_batch import gesture_item
    from text2behaviour.pipeline.options import SynthesisOptions
    from text2behaviour.pipeline.outputs import write_outputs
    from text2behaviour.pipeline.preview import start_preview
    from text2behaviour.pipeline.synthesizer import Synthesizer
    from text2behaviour.pipeline.threads import use_threads

    use_threads(1)
    s = Synthesizer.load(a.models)
    res: dict[tuple[str, str], list[float]] = {}
    frames = {}
    with tempfile.TemporaryDirectory() as tmp:
        rec_wav = Path(tmp) / "recording.wav"
        sp = s.synthesize(TEXTS["sentence"], SynthesisOptions(seed=1, video=False)).speech
        write_wav(rec_wav, sp.wav, sp.sample_rate)
        for _ in range(a.reps + 1):  # the first round warms up and is not counted
            for text_name, text in TEXTS.items():
                for mode in MODES:
                    o = SynthesisOptions(seed=1, video=mode != "no video")
                    t0 = time.perf_counter()
                    with start_preview(s, o, tmp) if mode == "ffmpeg beside" else contextlib.nullcontext() as p:
                        rec = write_outputs(s.synthesize(text, o), s, tmp, "utt", p)
                        assert (p is not None) == (mode == "ffmpeg beside") and (p is None or p._audio is None)
                    res.setdefault((text_name, mode), []).append(time.perf_counter() - t0)
                    frames[text_name] = rec["n_frames"]
            for mode in MODES:  # gesture on a recording, through t2b gesture's job
                o = SynthesisOptions(seed=1, video=mode != "no video")
                with mock.patch.object(preview, "start_gesture_preview", _no_preview) if mode == "render after" \
                        else contextlib.nullcontext():
                    job = gesture_item(s, o)
                t0 = time.perf_counter()
                rec = job({"id": "rec", "audio": str(rec_wav)}, Path(tmp))
                res.setdefault(("recording", mode), []).append(time.perf_counter() - t0)
                frames["recording"] = rec["n_frames"]
    med = {k: statistics.median(v[1:]) * 1e3 for k, v in res.items()}
    print(machine())
    rows = []
    for text_name in (*TEXTS, "recording"):
        base = med[(text_name, "no video")]
        print(f"  {text_name} ({frames[text_name]} frames): " + ", ".join(
            f"{m} {med[(text_name, m)]:.0f} ms" for m in MODES))
        after, beside = med[(text_name, "render after")] - base, med[(text_name, "ffmpeg beside")] - base
        print(f"    the video adds {after:.0f} ms rendered after, {beside:.0f} ms with ffmpeg beside "
              f"({beside / after:.2f}x)")
        rows.append({"name": f"mp4 preview's added wall time, {text_name} ({frames[text_name]} frames)",
                     "value": round(beside), "unit": "ms", "target": "", "met": None,
                     "note": f"{after:.0f} ms with the render after the synthesis; no video {base:.0f} ms"})
    summary(rows)


def _no_preview(*args, **kwargs):
    return contextlib.nullcontext(None)


if __name__ == "__main__":
    main()
