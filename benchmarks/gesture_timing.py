"""Issue 30's targets in one run: does the gesture model move with the speech, and does its body
below the waist live, beside the training motion? Figures and a target check (no test asserts
them: tests/unit/test_gesture_audio_use.py and test_evaluation_timing.py hold the claims).

    nice -n 15 env OMP_NUM_THREADS=1 .venv/bin/python benchmarks/gesture_timing.py \
        [--model gesture.safetensors] [--corpus data/demo/gesture] [--speech data/demo/speech] \
        [--heldout data/demo/gesture-heldout.txt] [--unseen 20] [--train 40] [--json out.json]

Sets (every figure by evaluation/timing_report.py: the BVH's own forward kinematics, RMS loudness
and librosa onsets, never the model's control features):
- training motion: the first --train corpus clips (NAME.bvh on NAME.wav);
- model, unseen natural recordings: the five LibriVox clips (pocketsphinx-testdata) and the first
  --unseen held-out corpus utterances (speech no gesture training saw, data/demo/gesture-heldout.txt);
- model, t2b's own spontaneous speech: `t2b tts --breaths auto --fillers auto` of 24 texts of two
  sentences each from the speech corpus's held-out sentences (--speech DIR/heldout.txt: split off
  before the corpus was built, so neither the TTS nor the gesture model trained on them), the
  product's spontaneous mode: pauses, breaths and fillers as a user gets them;
- model, t2b's plain speech: `t2b tts` of 8 texts of three everyday sentences each
  (recipes/demo/everyday.txt), so that the set has pauses (between sentences): one sentence alone
  has almost none of 0.25 s or more (10 single sentences gave 44 pause frames in 40 samples).
  Evenly paced, alike in shape and few: any text's onsets fall near any motion's beats about as
  often as its own's, so beat alignment has little power here (docs/gesture.md);
- model, teacher speech (--teacher NAME): that voice speaking the plain texts (recipes/demo/teachers.py).
The model samples each recording --samples times (seeds from samples * k; its default
temperature and smoothing, or --temperature / --smoothing); each sample is a file of the set.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "recipes" / "demo"))
sys.path.insert(0, str(ROOT / "benchmarks"))
from _common import add_gesture_data_args  # noqa: E402


def _pairs_corpus(corpus: Path, n: int):
    from text2behaviour.core.audio import read_audio
    from text2behaviour.gesture.bvh import read_bvh

    out = []
    for b in sorted(corpus.glob("*.bvh"))[:n]:
        out.append((read_bvh(b), *read_audio(b.with_suffix(".wav"))))
    return out


def _recordings(speech: Path, heldout: Path, n: int) -> list[tuple[str, np.ndarray, int]]:
    from text2behaviour.core.audio import read_audio
    from text2behaviour.evaluation import mos

    out = [(Path(p).stem, *read_audio(p)) for p, _ in mos.librivox_clips()]
    ids = [ln.strip() for ln in heldout.read_text().splitlines() if ln.strip()][:n] if heldout.is_file() else []
    out += [(i, *read_audio(speech / "wavs" / f"{i}.wav")) for i in ids]
    return out


def _texts(n: int = 8, per_text: int = 3) -> list[str]:
    lines = (ROOT / "recipes/demo/everyday.txt").read_text().splitlines()
    sents = [s.strip() for s in lines if s.strip() and not s.startswith("#")]
    return [" ".join(sents[i:i + per_text]) for i in range(0, n * per_text, per_text)]


def _spontaneous_texts(speech: Path, n: int = 24, per_text: int = 2) -> list[str]:
    """n texts of per_text consecutive held-out sentences of the speech corpus (its heldout.txt)."""
    path = speech / "heldout.txt"
    sents = [ln.strip() for ln in path.read_text().splitlines() if ln.strip()] if path.is_file() else []
    if len(sents) < n * per_text:
        sys.exit(f"error: {path}: {len(sents)} held-out sentences, {n * per_text} needed (recipes/demo/make_speech.py "
                 "writes them)")
    return [" ".join(sents[i:i + per_text]) for i in range(0, n * per_text, per_text)]


def _own_speech(texts: list[str], auto: bool = False) -> list[tuple[str, np.ndarray, int]]:
    """`t2b tts` of each text; auto: breaths and fillers placed by the TTS (--breaths/--fillers auto)."""
    from text2behaviour.pipeline.options import SynthesisOptions
    from text2behaviour.pipeline.synthesizer import Synthesizer

    s = Synthesizer.load(need=("tts", "vocoder"))
    o = SynthesisOptions(breaths="auto", fillers="auto") if auto else None
    return [(f"t2b_{k}", (sp := s.speak(t, o)).wav, sp.sample_rate) for k, t in enumerate(texts)]


def _teacher_speech(name: str) -> list[tuple[str, np.ndarray, int]]:
    from teachers import Teacher, missing

    if why := missing(name):
        sys.exit(f"error: --teacher {name}: {why}")
    return [(f"{name}_{k}", w, sr) for k, (w, sr) in enumerate(Teacher(name).synth(_texts()))]


def _model_pairs(g, recs, temperature=None, smoothing=None, samples=1):
    kw = {k: v for k, v in (("temperature", temperature), ("smoothing", smoothing)) if v is not None}
    return [(g.to_bvh(x), w, sr) for k, (_, w, sr) in enumerate(recs)
            for x in g.sample(w, sr, seed=samples * k, n_samples=samples, **kw)]


def targets(train: dict, model: dict) -> dict[str, bool]:
    """Issue 30's targets for one model set against the training motion."""
    lb_t, lb_m = train.get("lower_body") or {}, model.get("lower_body") or {}
    out = {
        "r0 >= 0.25": model["r0"] >= 0.25,
        "r0 within 0.1 of training": abs(model["r0"] - train["r0"]) <= 0.1,
        "best lag within 0.3 s of training": abs(model["best_lag_s"] - train["best_lag_s"]) <= 0.3 + 1e-9,
        "speech/pause >= 1.2": model["speech_pause_ratio"] >= 1.2,
        "speech/pause within 20 % of training": abs(model["speech_pause_ratio"] / train["speech_pause_ratio"] - 1)
        <= 0.2,
        "beat alignment above shuffled (95 % CI)": model["beat_align_diff_ci95"][0] > 0,
    }
    if lb_t and lb_m:
        out["hips position sd within 50 %"] = abs(lb_m["hips_position_sd"] / lb_t["hips_position_sd"] - 1) <= 0.5
        out["every hip/leg rotation sd within 50 %"] = all(
            abs(lb_m["rotation_sd"][j] / lb_t["rotation_sd"][j] - 1) <= 0.5 for j in lb_t["rotation_sd"])
        out["foot sliding <= 1 cm/s"] = lb_m["foot_slide_cm_s"] <= 1.0
        out["planted feet within 2 cm of the floor"] = lb_m["foot_floor_cm"] <= 2.0
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    add_gesture_data_args(ap)
    ap.add_argument("--train", type=int, default=40)
    ap.add_argument("--no-tts", action="store_true")
    ap.add_argument("--teacher", default=None, help="also the model on this teacher voice speaking t2b's plain texts "
                    "(recipes/demo/teachers.py, e.g. rhvoice-bdl)")
    ap.add_argument("--temperature", type=float, default=None, help="sampling temperature (default: the model's)")
    ap.add_argument("--smoothing", type=float, default=None, help="output smoothing, frames (default: the model's)")
    ap.add_argument("--samples", type=int, default=1, help="samples per recording (each its own file in the set)")
    ap.add_argument("--json", default=None)
    a = ap.parse_args()
    from text2behaviour.core.model_lookup import find_model
    from text2behaviour.evaluation.timing_report import format_timing, set_timing
    from text2behaviour.gesture.inference import GestureModel

    t0 = time.perf_counter()
    model = a.model or str(find_model("gesture"))
    g = GestureModel.from_artifact(model)
    sets = {"training motion": set_timing(_pairs_corpus(Path(a.corpus), a.train))}
    recs = _recordings(Path(a.speech), Path(a.heldout), a.unseen)
    sets["model, unseen recordings"] = set_timing(_model_pairs(g, recs, a.temperature, a.smoothing, a.samples))
    if not a.no_tts:
        sets["model, t2b spontaneous speech"] = set_timing(_model_pairs(
            g, _own_speech(_spontaneous_texts(Path(a.speech)), auto=True), a.temperature, a.smoothing, a.samples))
        sets["model, t2b plain speech"] = set_timing(_model_pairs(g, _own_speech(_texts()), a.temperature, a.smoothing,
                                                                  a.samples))
    if a.teacher:
        sets[f"model, {a.teacher} speech of the plain texts"] = set_timing(
            _model_pairs(g, _teacher_speech(a.teacher), a.temperature, a.smoothing, a.samples))
    print(f"model {model}; {len(recs)} unseen recordings; {time.perf_counter() - t0:.0f} s")
    print("\n".join(format_timing(sets)))
    checks = {n: targets(sets["training motion"], s) for n, s in sets.items() if n != "training motion"}
    for n, c in checks.items():
        print(f"\n{n}:")
        for k, ok in c.items():
            print(f"  {'PASS' if ok else 'FAIL'}  {k}")
    if a.json:
        clean = {n: {k: v for k, v in s.items() if not k.startswith("_")} for n, s in sets.items()}
        blob = json.dumps({"model": os.path.basename(model), "sets": clean, "targets": checks}, indent=1,
                          default=lambda v: None if isinstance(v, float) and not math.isfinite(v) else v)
        with tempfile.NamedTemporaryFile("w", dir=os.path.dirname(os.path.abspath(a.json)), delete=False) as f:
            f.write(blob)
        os.replace(f.name, a.json)


if __name__ == "__main__":
    main()
