"""Are breaths and fillers realised? Each TTS voice speaks 10 prompts with written [breath], uh
and um. Counts follow evaluation/tts_metrics.realisation (the project's rule: a breath realised
when its span is >= 0.1 s and its level lies between -65 dBFS and 6 dB under the utterance's
phones, a filler when >= 0.1 s and no more than 12 dB under them); beside them each breath's
span and level against the phones (dB) and each filler's span. Issue 29's realistic filler
lengths: uh 0.2-0.5 s, um 0.3-0.7 s.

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


def measure(path: str | None) -> dict:
    from text2behaviour.evaluation.tts_metrics import level_db, realisation
    from text2behaviour.pipeline.synthesizer import Synthesizer

    synth = Synthesizer.load(tts=path, need=("tts", "vocoder"))
    counts = {"breaths": 0, "breaths_realised": 0, "fillers": 0, "fillers_realised": 0}
    breaths, fillers = [], {"uh": [], "um": []}
    for text in PROMPTS:
        sp = synth.speak(text)
        sr, w = sp.sample_rate, sp.wav
        r = realisation(w, sr, sp.tokens)
        for k in counts:
            counts[k] += r[k]
        for t in sp.tokens:
            if t["kind"] == "breath":
                seg = w[int(t["start"] * sr): int(t["end"] * sr)]
                breaths.append({"s": t["end"] - t["start"], "db_re_speech": level_db(seg) - r["speech_level_db"]})
            elif t["kind"] == "filler":
                fillers.setdefault(t["symbol"].strip("[]").lower(), []).append(t["end"] - t["start"])
    return {**counts,
            "breath_median_s": float(np.median([b["s"] for b in breaths])) if breaths else None,
            "breath_median_db_re_speech": float(np.median([b["db_re_speech"] for b in breaths])) if breaths else None,
            "fillers_by_word": {k: {"n": len(v), "min_s": min(v), "max_s": max(v)} for k, v in fillers.items() if v}}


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
        f = "; ".join(f"{k} {v['n']}: {v['min_s']:.2f}-{v['max_s']:.2f} s" for k, v in r["fillers_by_word"].items())
        print(f"{name}: breaths {r['breaths_realised']}/{r['breaths']} realised (median {r['breath_median_s']:.2f} s, "
              f"{r['breath_median_db_re_speech']:.1f} dB re the phones); fillers {r['fillers_realised']}/"
              f"{r['fillers']} realised ({f})", flush=True)
    if a.json:
        write_json_atomic(a.json, {"prompts": PROMPTS, "rows": rows})


if __name__ == "__main__":
    main()
