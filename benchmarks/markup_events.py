"""Are breaths and fillers realised? Each TTS voice speaks 10 prompts with written [breath], uh
and um; for each event token: its span (s), and for breaths the RMS level of the span against
the utterance's speech (dB). A breath counts as realised when its span is >= 0.1 s and its level
sits between digital silence and the speech (-45 .. -6 dB re the speech); a filler when its span
is >= 0.1 s. Issue 29's realistic filler lengths: uh 0.2-0.5 s, um 0.3-0.7 s.

    .venv/bin/python benchmarks/markup_events.py [--tts NAME=ARTIFACT ...] [--json FILE]
"""

from __future__ import annotations

import argparse
import os
import sys

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

from text2behaviour.core.io import write_json_atomic  # noqa: E402

PROMPTS = [
    "So [breath] I went to the market this morning.",
    "Um, I think we should leave a little earlier.",
    "Well, uh, that is not what I meant at all.",
    "It was late. [breath] Everyone had already gone home.",
    "And then, um, the lights went out.",
    "I asked her twice, [breath] and she still said no.",
    "Uh, could you say that again, please?",
    "We walked along the river [breath] until the sun went down.",
    "The answer is, um, probably yes.",
    "Honestly, [breath] uh, I have no idea.",
]


def _db(x: np.ndarray) -> float:
    return float(20 * np.log10(np.sqrt(np.mean(np.square(x, dtype=np.float64))) + 1e-12))


def measure(path: str | None) -> dict:
    from text2behaviour.pipeline.synthesizer import Synthesizer

    synth = Synthesizer.load(tts=path, need=("tts", "vocoder"))
    breaths, fillers = [], {"uh": [], "um": []}
    for text in PROMPTS:
        sp = synth.speak(text)
        sr, w = sp.sample_rate, sp.wav
        speech = np.concatenate([w[int(t["start"] * sr): int(t["end"] * sr)] for t in sp.tokens
                                 if t["kind"] == "word"] or [w])
        ref = _db(speech)
        for t in sp.tokens:
            span = t["end"] - t["start"]
            if t["kind"] == "breath":
                seg = w[int(t["start"] * sr): int(t["end"] * sr)]
                breaths.append({"s": span, "db_re_speech": _db(seg) - ref if len(seg) else float("-inf")})
            elif t["kind"] == "filler":
                fillers.setdefault(t["symbol"].strip("[]").lower(), []).append(span)
    ok = [b for b in breaths if b["s"] >= 0.1 and -45 <= b["db_re_speech"] <= -6]
    return {"breaths": len(breaths), "breaths_realised": len(ok),
            "breath_median_s": float(np.median([b["s"] for b in breaths])) if breaths else None,
            "breath_median_db_re_speech": float(np.median([b["db_re_speech"] for b in breaths])) if breaths else None,
            "fillers": {k: {"n": len(v), "realised": sum(x >= 0.1 for x in v),
                            "min_s": min(v), "max_s": max(v)} for k, v in fillers.items() if v}}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--tts", action="append", default=None, help="NAME=ARTIFACT (repeatable; default: shipped)")
    ap.add_argument("--json", default=None)
    a = ap.parse_args()
    import torch

    torch.set_num_threads(1)
    rows = {}
    for spec in a.tts or ["shipped="]:
        name, _, path = spec.partition("=")
        rows[name] = measure(path or None)
        r = rows[name]
        f = "; ".join(f"{k} {v['realised']}/{v['n']} {v['min_s']:.2f}-{v['max_s']:.2f} s"
                      for k, v in r["fillers"].items())
        print(f"{name}: breaths {r['breaths_realised']}/{r['breaths']} (median {r['breath_median_s']:.2f} s, "
              f"{r['breath_median_db_re_speech']:.1f} dB re speech); fillers {f}", flush=True)
    if a.json:
        write_json_atomic(a.json, {"prompts": PROMPTS, "rows": rows})


if __name__ == "__main__":
    main()
