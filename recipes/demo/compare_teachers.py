"""Measure candidate teachers on unseen everyday sentences: naturalness (Distill-MOS), pocketsphinx
WER, the same two after our MelSpec + Griffin-Lim (what a TTS trained on that voice can reach with
our default vocoder), synthesis speed, and each voice's licence and data lineage.

    nice -n 10 env OMP_NUM_THREADS=1 .venv/bin/python recipes/demo/compare_teachers.py \
        [--sentences recipes/demo/everyday.txt] [--teachers a,b] [--json out.json] [--wavs DIR]

Rows for every installed teacher (teachers.py says how to install the others), for our own
`t2b tts` (the shipped models + Griffin-Lim) and for real read speech (the LibriVox clips of
pocketsphinx-testdata; their own text, so their WER is on other sentences). Torch and the
teachers run on one thread. The table goes in docs/DECISIONS.md.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np
import torch

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from teachers import LICENCES, TEACHERS, Teacher, missing  # noqa: E402

from text2behaviour.core.audio import read_audio, write_wav  # noqa: E402
from text2behaviour.core.io import write_json_atomic  # noqa: E402
from text2behaviour.evaluation import mos  # noqa: E402
from text2behaviour.evaluation.asr import transcribe, wer  # noqa: E402
from text2behaviour.vocoder.base import copy_synthesis  # noqa: E402

HERE = os.path.dirname(os.path.abspath(__file__))


def read_sentences(path: str) -> list[str]:
    with open(path, encoding="utf-8") as f:
        return [ln.strip() for ln in f if ln.strip() and not ln.startswith("#")]


def unseen_speech(teachers: list[str], rate: int) -> dict[str, list[tuple[np.ndarray, str]]]:
    """Speech no model was trained on, name -> [(waveform at `rate`, transcript)]: each installed
    teacher speaking everyday.txt (one skipped with its reason printed when missing), and the
    LibriVox clips as "LibriVox" when installed."""
    from text2behaviour.core.audio import resample

    out = {}
    sents = read_sentences(os.path.join(HERE, "everyday.txt"))
    for t in teachers:
        why = missing(t)
        if why:
            print(f"skipped {t}: {why}", flush=True)
            continue
        out[t] = [(resample(w, sr, rate), s) for (w, sr), s in zip(Teacher(t).synth(sents), sents, strict=True)]
    clips = mos.librivox_clips()
    if clips:
        out["LibriVox"] = [(read_audio(p, rate)[0], s) for p, s in clips]
    return out


def check_unseen(sents: list[str]) -> int:
    """How many of the sentences are WordNet examples (the demo corpus text); -1 if unknown."""
    import re

    from textsource import load_sentences
    from textsource import missing as text_missing

    if text_missing():
        return -1
    key = lambda s: re.sub(r"[^a-z ]", "", s.lower()).strip()  # noqa: E731
    pool = {key(s) for s in load_sentences()}
    return sum(key(s) in pool for s in sents)


def measure(name: str, audio: list[tuple[np.ndarray, int]], sents: list[str] | None, gl, wav_dir: str | None,
            resynth: bool = True) -> dict:
    """MOS and WER of the audio as it is and (resynth) after our MelSpec + Griffin-Lim."""
    voc = [(copy_synthesis(gl, w, sr), gl.sample_rate) for w, sr in audio] if resynth else audio
    row: dict = {"name": name, "files": len(audio), "sample_rate": audio[0][1],
                 "audio_s": sum(len(w) / sr for w, sr in audio)}
    for tag, items in (("", audio), ("_gl", voc))[: 2 if resynth else 1]:
        scores = mos.score_many(items)
        row["mos" + tag], row["mos_std" + tag] = float(np.mean(scores)), float(np.std(scores))
        if sents is not None:
            row["wer" + tag] = wer(sents, [transcribe(w, sr) for w, sr in items])
    if wav_dir:
        tag = name.split(" ")[0]
        for i, ((w, sr), (v, vsr)) in enumerate(zip(audio[:3], voc[:3], strict=True)):
            write_wav(os.path.join(wav_dir, f"{tag}_{i}.wav"), w, sr)
            if resynth:
                write_wav(os.path.join(wav_dir, f"{tag}_{i}_gl.wav"), v, vsr)
    return row


def _f(r: dict, k: str, pct: bool = False) -> str:
    if k not in r:
        return "-"
    return f"{100 * r[k]:.1f}" if pct else f"{r[k]:.2f}"


def table(rows: list[dict]) -> str:
    out = ["| speech | Distill-MOS | WER % | via MelSpec + GL: MOS | WER % | synth RTF | sr | clean licence "
           "| data lineage |",
           "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lic = LICENCES.get(r["name"])
        out.append(f"| {r['name']} | {_f(r, 'mos')} ± {_f(r, 'mos_std')} | {_f(r, 'wer', True)} | {_f(r, 'mos_gl')} | "
                   f"{_f(r, 'wer_gl', True)} | {_f(r, 'synth_rtf')} | {r['sample_rate']} | "
                   f"{('yes' if lic[2] else 'no') if lic else '-'} | {lic[1] if lic else r.get('note', '')} |")
    return "\n".join(out)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sentences", default=os.path.join(HERE, "everyday.txt"))
    ap.add_argument("--teachers", default=",".join(TEACHERS))
    ap.add_argument("--models", default=None, help="models folder for the `t2b tts` row (default: shipped)")
    ap.add_argument("--resynth", default="flite-rms,festival-slt-hts,rhvoice-bdl,piper-joe",
                    help="teachers also measured through our MelSpec + Griffin-Lim ('all' for every one)")
    ap.add_argument("--no-ours", action="store_true", help="skip the `t2b tts` and LibriVox rows")
    ap.add_argument("--json", default=None, help="write all rows here")
    ap.add_argument("--wavs", default=None, help="write the first 3 clips of every row here, for listening")
    args = ap.parse_args()
    torch.set_num_threads(1)
    mos.require("compare_teachers.py")
    from text2behaviour.pipeline.synthesizer import Synthesizer

    sents = read_sentences(args.sentences)
    seen = check_unseen(sents)
    if seen > 0:
        raise SystemExit(f"error: {seen} of {args.sentences} are WordNet (training) sentences")
    synth = Synthesizer.load(args.models, vocoder="griffinlim")
    gl = synth.vocoder
    print(f"{len(sents)} sentences from {args.sentences} (WordNet overlap: {seen}); "
          f"torch {torch.get_num_threads()} thread",
          flush=True)
    rows = []
    for name in args.teachers.split(","):
        why = missing(name)
        if why:
            print(f"{name}: skipped: {why}", flush=True)
            rows.append({"name": name, "skipped": why})
            continue
        t0 = time.perf_counter()
        audio = Teacher(name).synth(sents)
        dt = time.perf_counter() - t0
        resynth = args.resynth == "all" or name in args.resynth.split(",")
        row = measure(name, audio, sents, gl, args.wavs, resynth=resynth)
        row["synth_rtf"] = dt / row["audio_s"]
        rows.append(row)
        print(json.dumps(row), flush=True)
    if not args.no_ours:
        t0 = time.perf_counter()
        audio = [(sp.wav, sp.sample_rate) for sp in (synth.speak(s) for s in sents)]
        row = measure("t2b tts (shipped + Griffin-Lim)", audio, sents, gl, args.wavs, resynth=False)
        row["synth_rtf"] = (time.perf_counter() - t0) / row["audio_s"]
        row["note"] = "recipes/demo: trained on flite-rms speech of WordNet sentences"
        rows.append(row)
        print(json.dumps(row), flush=True)
    clips = [] if args.no_ours else mos.librivox_clips()
    if clips:
        audio = [read_audio(p) for p, _ in clips]
        row = measure("LibriVox (real read speech)", audio, None, gl, args.wavs)
        row["wer"] = wer([t for _, t in clips], [transcribe(w, sr) for w, sr in audio])
        row["note"] = "pocketsphinx-testdata, 5 clips, public domain; WER on their own text"
        rows.append(row)
    done = [r for r in rows if "skipped" not in r]
    print("\n" + table(done))
    if args.json:
        write_json_atomic(args.json, {"sentences": sents, "rows": rows})


if __name__ == "__main__":
    main()
