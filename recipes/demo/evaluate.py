"""Measured quality of the shipped default models, for docs/MODEL_CARD.md.

    .venv/bin/python recipes/demo/evaluate.py --data data/demo --models text2behaviour/assets/models \
        --out docs/model_card_figures.json [--prompts 200] [--wer 50] [--style-clips 8]

1. Stop/alignment: `--prompts` prompts (single sentences, markup, long paragraphs of 600-1500
   characters) through the TTS; a prompt succeeds when every chunk stopped with all tokens attended.
2. Intelligibility and naturalness: pocketsphinx WER and (with distillmos) Distill-MOS of our TTS
   (Griffin-Lim) on the held-out sentences, against the teacher's own audio of the same sentences
   (the teacher recorded in the corpus's corpus.json) and that audio through our vocoder.
3. Breath/filler realisation: on prompts with [breath] and fillers, the share of breath tokens
   whose time span is 0.1 s or longer and sounds like a breath (level between -65 dBFS and
   6 dB under the utterance's speech level), and of fillers 0.1 s or longer and voiced.
4. Gesture style adherence: for each control alone, gestures sampled at requested quantiles
   0.1 ... 0.9 on the last `--style-clips` utterances of the corpus (held out from the gesture
   training and from the style calibration fit) at the default temperature and smoothing, measured
   with gesture/style.py: Pearson and Spearman correlation of requested quantile vs realised value,
   the realised mean and mean realised quantile (the artifact's training table) per level. The
   independent measurement with LibriVox readings is benchmarks/style_adherence.py.
"""

from __future__ import annotations

import argparse
import os
import random
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from text2behaviour.core.io import write_json_atomic  # noqa: E402
from text2behaviour.gesture.defaults import DEFAULT_SMOOTHING, DEFAULT_TEMPERATURE  # noqa: E402
from text2behaviour.pipeline.options import SynthesisOptions  # noqa: E402
from text2behaviour.pipeline.synthesizer import Synthesizer  # noqa: E402


def _db(x: np.ndarray) -> float:
    return float(20 * np.log10(np.sqrt(np.mean(np.square(x))) + 1e-9))


def prompts(n: int, seed: int = 0) -> list[str]:
    from textsource import split_sentences

    train, heldout = split_sentences(0)
    pool = train[-3000:]  # the far end of the seeded pool: the corpus used the start
    rng = random.Random(seed)
    out = list(heldout)
    n_long = max(1, n // 10)
    n_markup = max(1, n // 5)
    while len(out) < n - n_long - n_markup:
        out.append(rng.choice(pool))
    for _ in range(n_markup):
        a, b = rng.sample(pool, 2)
        out.append(f"So, uh, {a[0].lower() + a[1:]} [breath] Um, {b[0].lower() + b[1:]} [pause=0.4] Right.")
    for k in range(n_long):
        para, want = "", (2000 if k == n_long - 1 else rng.randint(600, 1500))  # the last one: >= 2,000 characters
        while len(para) < want:
            para += rng.choice(pool) + " "
        out.append(para.strip())
    return out[:n]


def stop_test(s: Synthesizer, texts: list[str]) -> dict:
    """Every prompt must finish with every token attended (by construction for a durations
    model); seconds per character and the longest phone show that none babbles or stalls."""
    ok, t0, audio = 0, time.perf_counter(), 0.0
    failures, rate, longest_phone = [], [], 0.0
    for i, t in enumerate(texts):
        out = s.tts.synthesize(t)
        audio += out.duration_s
        rate.append(out.duration_s / len(t))
        longest_phone = max([longest_phone] + [k["end"] - k["start"] for k in out.tokens if k["kind"] == "phone"])
        if out.finished:
            ok += 1
        else:
            failures.append(i)
    el = time.perf_counter() - t0
    long = [i for i, t in enumerate(texts) if len(t) >= 600]
    longest = max(range(len(texts)), key=lambda i: len(texts[i]))
    return {"prompts": len(texts), "finished": ok, "success_rate": ok / len(texts),
            "long_paragraphs": len(long), "long_finished": sum(1 for i in long if i not in failures),
            "longest_chars": len(texts[longest]), "longest_finished": longest not in failures,
            "failed_prompt_indices": failures[:20], "mel_rtf": el / max(audio, 1e-9),
            "seconds_per_char_min_max": [min(rate), max(rate)], "longest_phone_s": longest_phone}


def corpus_teacher(data: str) -> str:
    """The teacher that spoke the training corpus (its corpus.json), else the recipe default."""
    import json

    from teachers import DEFAULT_TEACHER

    path = os.path.join(data, "speech", "corpus.json")
    if os.path.isfile(path):
        with open(path, encoding="utf-8") as f:
            return json.load(f).get("teacher", DEFAULT_TEACHER)
    return DEFAULT_TEACHER


def wer_test(s: Synthesizer, heldout: list[str], teacher: str) -> dict:
    """WER (pocketsphinx) and, with distillmos installed, Distill-MOS of our speech, of the
    teacher's and of the teacher's through our MelSpec and vocoder (the ceiling the TTS can reach)."""
    from teachers import Teacher

    from text2behaviour.evaluation import mos
    from text2behaviour.evaluation.asr import norm_words, transcribe, wer
    from text2behaviour.vocoder.base import copy_synthesis

    ours, hyps, refs = [], [], []
    for sent in heldout:
        sp = s.speak(sent)
        ours.append((sp.wav, sp.sample_rate))
        hyps.append(transcribe(sp.wav, sp.sample_rate))
        refs.append(" ".join(norm_words(sent)))
    audio = Teacher(teacher).synth(list(heldout))
    voc = [(copy_synthesis(s.vocoder, w, sr), s.vocoder.sample_rate) for w, sr in audio]
    out = {"sentences": len(heldout), "words": sum(len(r.split()) for r in refs), "teacher": teacher,
           "wer_ours": wer(refs, hyps), "wer_teacher": wer(refs, [transcribe(w, sr) for w, sr in audio]),
           "wer_teacher_vocoded": wer(refs, [transcribe(w, sr) for w, sr in voc]),
           "examples": list(zip(refs[:3], hyps[:3], strict=True))}
    if mos.available():
        for key, items in (("mos_ours", ours), ("mos_teacher", audio), ("mos_teacher_vocoded", voc)):
            out[key] = float(np.mean(mos.score_many(items)))
    return out


def _span(sp, tok: dict) -> np.ndarray:
    sr = sp.sample_rate
    return sp.wav[int(tok["start"] * sr): int(tok["end"] * sr)]


def breath_filler_test(s: Synthesizer, texts: list[str]) -> dict:
    b_ok = b_n = f_ok = f_n = 0
    for t in texts:
        sp = s.speak(t)
        speech = [tok for tok in sp.tokens if tok["kind"] == "phone"]
        if not speech:
            continue
        level = _db(np.concatenate([_span(sp, tok) for tok in speech]))
        for tok in sp.tokens:
            seg = _span(sp, tok)
            dur = tok["end"] - tok["start"]
            if tok["kind"] == "breath":
                b_n += 1
                b_ok += int(dur >= 0.1 and -65 <= _db(seg) <= level - 6)
            elif tok["kind"] == "filler":
                f_n += 1
                f_ok += int(dur >= 0.1 and _db(seg) >= level - 12)
    return {"breaths": b_n, "breaths_realised": b_ok, "fillers": f_n, "fillers_realised": f_ok,
            "breath_rate": b_ok / max(b_n, 1), "filler_rate": f_ok / max(f_n, 1)}


def style_test(s: Synthesizer, wavs: list[tuple[np.ndarray, int]]) -> dict:
    from scipy.stats import spearmanr

    from text2behaviour.gesture.style import style_features

    g = s.gesture_model
    levels = [0.1, 0.3, 0.5, 0.7, 0.9]
    res = {}
    for ci, name in enumerate(g.style_names):
        req, got, gotq = [], [], []
        for k, (wav, sr) in enumerate(wavs):
            for q in levels:
                m = s.gesture(wav, sr, SynthesisOptions(style={name: q}, seed=k))[0]  # default T and smoothing
                feat = style_features(g.to_bvh(m))[:, ci]
                req.append(q)
                got.append(float(feat.mean()))
                gotq.append(float(np.mean(g.quantiles.to_quantile(name, feat))))
        req, got, gotq = map(np.asarray, (req, got, gotq))
        mq = {str(q): float(gotq[req == q].mean()) for q in levels}
        res[name] = {"pearson_r": float(np.corrcoef(req, got)[0, 1]),
                     "spearman": float(spearmanr(req, got).statistic),
                     "mean_realised_by_quantile": {str(q): float(got[req == q].mean()) for q in levels},
                     "mean_realised_quantile": mq,
                     "calibration_error": max(abs(v - float(q)) for q, v in mq.items())}
    res["settings"] = {"temperature": DEFAULT_TEMPERATURE, "smoothing": DEFAULT_SMOOTHING, "clips": len(wavs),
                       "calibrated": g.calibration is not None}
    return res


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--data", default="data/demo")
    ap.add_argument("--models", default="text2behaviour/assets/models")
    ap.add_argument("--out", default="docs/model_card_figures.json")
    ap.add_argument("--prompts", type=int, default=200)
    ap.add_argument("--wer", type=int, default=50)
    ap.add_argument("--style-clips", type=int, default=8)
    ap.add_argument("--skip", nargs="*", default=[], choices=["stop", "wer", "breath", "style"],
                    help="sections not to re-measure (their figures already in --out are kept)")
    a = ap.parse_args()
    import soundfile as sf
    from textsource import split_sentences

    s = Synthesizer.load(a.models)
    figures: dict = {}
    if a.skip and os.path.isfile(a.out):  # re-measure some sections, keep the others
        import json

        with open(a.out, encoding="utf-8") as f:
            figures = json.load(f)
    figures["models"] = s.describe()
    texts = prompts(a.prompts)
    if "eval_seconds" in figures and "section_seconds" not in figures:  # written before sections were timed
        figures["section_seconds"] = {"unsplit (earlier run)": figures["eval_seconds"]}
    seconds = figures.setdefault("section_seconds", {})  # kept for the sections --skip leaves alone

    def timed(name: str, fn):
        t0 = time.perf_counter()
        out = fn()
        seconds[name] = round(time.perf_counter() - t0, 1)
        print(name, out, flush=True)
        return out

    if "stop" not in a.skip:
        figures["stop"] = timed("stop", lambda: stop_test(s, texts))
    if "wer" not in a.skip:
        figures["intelligibility"] = timed(
            "wer", lambda: wer_test(s, split_sentences(0)[1][: a.wer], corpus_teacher(a.data)))
    if "breath" not in a.skip:
        figures["breath_filler"] = timed(
            "breath", lambda: breath_filler_test(s, [t for t in texts if "[breath]" in t][:30]))
    if "style" not in a.skip:
        def style():
            ids = sorted(os.listdir(os.path.join(a.data, "speech", "wavs")))[-a.style_clips:]
            return style_test(s, [sf.read(os.path.join(a.data, "speech", "wavs", i), dtype="float32") for i in ids])

        figures["style"] = timed("style", style)
    figures["eval_seconds"] = round(sum(seconds.values()), 1)  # of the sections measured, this run or before
    write_json_atomic(a.out, figures)
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
