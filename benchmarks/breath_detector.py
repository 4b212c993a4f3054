"""Breath detector precision/recall (event level: overlap counts) on annotated audio.

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/breath_detector.py [--demo data/demo/speech] [--n 200] [--skip 25]

1. constructed audio: speech-like signal (harmonic voiced syllables with formant colouring,
   fricative bursts, pauses) with inhalation noise from recipes/demo/breath.py at 15-25 dB
   under the speech, known spans (the unit test's generator);
2. the demo corpus (flite speech + synthetic inhalations, data/demo/speech/annotations.jsonl),
   when present.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests" / "unit"))

from text2behaviour.core.audio import read_audio  # noqa: E402
from text2behaviour.tts.corpus import detect_breaths, event_scores  # noqa: E402


def pooled(pairs):
    d = sum(len(a) for a, _ in pairs)
    t = sum(len(b) for _, b in pairs)
    tp_d = sum(event_scores(a, b)["precision"] * len(a) for a, b in pairs)
    tp_t = sum(event_scores(a, b)["recall"] * len(b) for a, b in pairs)
    p, r = tp_d / max(d, 1), tp_t / max(t, 1)
    return {"precision": round(p, 3), "recall": round(r, 3), "f1": round(2 * p * r / max(p + r, 1e-9), 3),
            "detected": d, "true": t}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--demo", default=str(ROOT / "data" / "demo" / "speech"))
    ap.add_argument("--n", type=int, default=200)
    ap.add_argument("--skip", type=int, default=25, help="files skipped (the thresholds were set on the first 25)")
    a = ap.parse_args()
    from test_tts_corpus import speech_with_breaths

    pairs, t0, secs = [], time.perf_counter(), 0.0
    for seed in range(20):
        wav, sr, truth = speech_with_breaths(seed)
        pairs.append((detect_breaths(wav, sr), truth))
        secs += len(wav) / sr
    print("constructed", pooled(pairs), f"RTF {(time.perf_counter() - t0) / secs:.4f}")
    ann = Path(a.demo) / "annotations.jsonl"
    if ann.is_file():
        pairs, t0, secs = [], time.perf_counter(), 0.0
        for line in ann.read_text().splitlines()[a.skip: a.skip + a.n]:
            r = json.loads(line)
            wav, sr = read_audio(Path(a.demo) / "wavs" / f"{r['id']}.wav")
            truth = [(e["start"], e["end"]) for e in r["events"] if e["type"] == "breath"]
            pairs.append((detect_breaths(wav, sr), truth))
            secs += len(wav) / sr
        print(f"demo corpus ({len(pairs)} files, {secs / 60:.1f} min)", pooled(pairs),
              f"RTF {(time.perf_counter() - t0) / secs:.4f}")


if __name__ == "__main__":
    main()
