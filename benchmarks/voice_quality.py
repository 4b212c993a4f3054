"""How natural and intelligible is a TTS, against its teacher and Piper, in one run?

Every system speaks the everyday sentences of recipes/demo/everyday.txt (unseen: none is a
WordNet training sentence). Per system: dithered and raw Distill-MOS (evaluation/mos.py),
pocketsphinx WER, the sharpness of its spectrum as a ratio to the first teacher's on the same
sentences (evaluation/sharpness.py: spectral contrast and temporal modulation; 1.0 = as sharp as
the teacher), filler and breath durations, and the synthesis real-time factor (one thread).

    nice -n 10 env OMP_NUM_THREADS=1 .venv/bin/python benchmarks/voice_quality.py \
        [--tts NAME=ARTIFACT ...] [--teachers rhvoice-bdl,piper-joe] [--json out.json] [--wavs DIR]

--tts defaults to the shipped TTS; each is paired with Griffin-Lim at its own MelSpec (the
product's default vocoder, numpy engine, as the artifact asks; `;harmonics=on|off`,
`;n_iter=N` and `;init=random|harmonic` after the artifact override it: core/harmonics.py's
sharpening, the iterations, the initial phase; `;refiner=off` or `;refiner=T1,T2,..` the
artifact's mel refiner left out or run at those flow times, tts/refiner.py).
Teachers that are not installed are skipped with the command that installs them
(recipes/demo/teachers.py).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "recipes", "demo"))

from text2behaviour.core.audio import write_wav  # noqa: E402
from text2behaviour.core.io import write_json_atomic  # noqa: E402
from text2behaviour.evaluation import mos  # noqa: E402
from text2behaviour.evaluation.asr import transcribe, wer  # noqa: E402
from text2behaviour.evaluation.sharpness import sharpness  # noqa: E402

SENTENCES = os.path.join(ROOT, "recipes", "demo", "everyday.txt")
KEYS = ("spectral_contrast_db", "temporal_modulation_db")


def read_sentences(path: str) -> list[str]:
    with open(path, encoding="utf-8") as f:
        return [ln.strip() for ln in f if ln.strip() and not ln.startswith("#")]


def ours(path: str | None, sents: list[str], gl: dict | None = None, refiner: str | tuple | None = None
         ) -> tuple[list[tuple[np.ndarray, int]], float, list[dict]]:
    """`t2b tts` of each sentence; gl: Griffin-Lim options replacing the ones the Synthesizer chose;
    refiner: "off" (the artifact's mel refiner left out) or its Euler steps' flow times."""
    from dataclasses import replace

    from text2behaviour.pipeline.synthesizer import Synthesizer

    synth = Synthesizer.load(tts=path, need=("tts", "vocoder"))
    synth.vocoder.config = replace(synth.vocoder.config, **(gl or {}))
    if refiner is not None and synth.tts.refiner is None:
        sys.exit(f"error: {path}: refiner={refiner!r} asked of a TTS without a mel refiner")
    if refiner == "off":
        synth.tts.refiner = None
    elif refiner is not None:
        synth.tts.refiner.cfg = replace(synth.tts.refiner.cfg, steps=len(refiner), times=refiner)
    synth.speak(sents[0])  # warm
    t0 = time.process_time()
    out = [synth.speak(s) for s in sents]
    cpu = time.process_time() - t0
    events = [t for sp in out for t in sp.tokens if t["kind"] in ("filler", "breath")]
    return [(sp.wav, sp.sample_rate) for sp in out], cpu, events


def tts_options(spec: str, opts: list[str]) -> tuple[dict, str | tuple | None]:
    """--tts's ;key=value options -> (GriffinLimConfig fields: harmonics on/off, n_iter, init;
    the refiner: None (the artifact's), "off" or its flow times)."""
    out: dict = {}
    refiner = None
    for o in opts:
        k, _, v = o.partition("=")
        if k == "refiner":
            try:
                from text2behaviour.tts.refiner import parse_times

                refiner = v if v == "off" else parse_times(v)
            except ValueError as e:
                sys.exit(f"error: --tts {spec}: refiner={v!r}: {e}")
        elif k == "harmonics" and v in ("on", "off"):
            out[k] = v == "on"
        elif k == "n_iter" and v.isdigit():
            out[k] = int(v)
        elif k == "init" and v in ("random", "harmonic"):
            out[k] = v
        else:
            sys.exit(f"error: --tts {spec}: unknown option {o!r} (harmonics=on|off, n_iter=N, init=random|harmonic, "
                     "refiner=off|T1,T2,..)")
    return out, refiner


def teacher(name: str, sents: list[str]) -> tuple[list[tuple[np.ndarray, int]] | None, float, str]:
    from teachers import Teacher, missing

    why = missing(name)
    if why:
        return None, 0.0, why
    t0 = time.perf_counter()  # teachers run in subprocesses: wall time, one at a time
    audio = Teacher(name).synth(sents)
    return audio, time.perf_counter() - t0, ""


def measure(name: str, audio, sents, seconds: float, ref: dict | None) -> dict:
    scored = [mos.score_with_raw(w, sr) for w, sr in audio]
    s = [sharpness(w, sr) for w, sr in audio]
    total = sum(len(w) / sr for w, sr in audio)
    row = {"name": name, "n": len(audio), "audio_s": total, "rtf": seconds / total,
           "mos": float(np.mean([d for d, _ in scored])), "mos_raw": float(np.mean([r for _, r in scored])),
           "mos_std": float(np.std([d for d, _ in scored])),
           "wer": wer(sents, [transcribe(w, sr) for w, sr in audio])}
    for k in KEYS:
        row[k] = float(np.nanmean([x[k] for x in s]))
        if ref is not None:
            row[k + "_ratio"] = row[k] / ref[k]
    return row


def event_stats(events: list[dict]) -> dict:
    """Durations of the breaths and of each filler word (seconds)."""
    groups: dict[str, list[float]] = {}
    for t in events:
        groups.setdefault("breath" if t["kind"] == "breath" else t["symbol"], []).append(t["end"] - t["start"])
    return {k: {"n": len(d), "median_s": float(np.median(d)), "min_s": float(min(d)), "max_s": float(max(d))}
            for k, d in groups.items()}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--tts", action="append", default=None,
                    help="NAME=ARTIFACT[;harmonics=on|off][;n_iter=N][;init=random|harmonic][;refiner=off|T1,..]: "
                    "Griffin-Lim with or without the harmonic sharpening, N iterations, its initial phase; the mel "
                    "refiner off or at these flow times (default: the artifact's; repeatable; default: shipped)")
    ap.add_argument("--teachers", default="rhvoice-bdl,piper-joe", help="the first is the sharpness reference")
    ap.add_argument("--sentences", default=SENTENCES)
    ap.add_argument("--json", default=None)
    ap.add_argument("--wavs", default=None, help="write the first 3 clips of every system here")
    a = ap.parse_args()
    import torch

    torch.set_num_threads(1)
    mos.require("voice_quality.py")
    sents = read_sentences(a.sentences)
    rows, ref = [], None
    for name in a.teachers.split(","):
        audio, secs, why = teacher(name, sents)
        if audio is None:
            print(f"{name}: skipped: {why}", flush=True)
            continue
        row = measure(name, audio, sents, secs, ref)
        ref = ref or {k: row[k] for k in KEYS}
        if a.wavs:
            for i, (w, sr) in enumerate(audio[:3]):
                write_wav(os.path.join(a.wavs, f"{name}_{i}.wav"), w, sr)
        rows.append(row)
        print(json.dumps(row), flush=True)
    for spec in a.tts or ["shipped="]:
        name, _, path = spec.partition("=")
        path, *opts = path.split(";")
        audio, cpu, events = ours(path or None, sents, *tts_options(spec, opts))
        row = measure(f"t2b tts {name}", audio, sents, cpu, ref)
        row["events"] = event_stats(events)
        if a.wavs:
            for i, (w, sr) in enumerate(audio[:3]):
                write_wav(os.path.join(a.wavs, f"{name}_{i}.wav"), w, sr)
        rows.append(row)
        print(json.dumps(row), flush=True)
    print(f"\n{len(sents)} sentences ({a.sentences}); sharpness ratios to {a.teachers.split(',')[0]}\n")
    print("| system | MOS (dithered) | MOS raw | WER | contrast ratio | modulation ratio | RTF |")
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['name']} | {r['mos']:.2f} ± {r['mos_std']:.2f} | {r['mos_raw']:.2f} | {100 * r['wer']:.1f} % | "
              f"{r.get('spectral_contrast_db_ratio', 1.0):.2f} | {r.get('temporal_modulation_db_ratio', 1.0):.2f} | "
              f"{r['rtf']:.3f} |")
    if a.json:
        write_json_atomic(a.json, {"sentences": sents, "rows": rows})


if __name__ == "__main__":
    main()
