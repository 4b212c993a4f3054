"""`t2b evaluate tts`: every TTS artifact in a models folder over a prompt set ->
report.md, report.json and PNG plots (alignment of the first prompt, phone durations)."""

from __future__ import annotations

import json
import os
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from text2behaviour.core.errors import InputError
from text2behaviour.core.io import ensure_dir, write_json_atomic, write_text_atomic
from text2behaviour.core.spectral import is_griffin_lim
from text2behaviour.evaluation import plots
from text2behaviour.evaluation import tts_metrics as tm

__all__ = ["read_prompt_file", "evaluate_tts", "format_tts_report"]


def read_prompt_file(path: str | os.PathLike) -> list[str]:
    """.txt (one prompt a line, '#' comments) or .jsonl ({"text": ...} a line) -> prompts."""
    p = Path(path)
    if not p.is_file():
        raise InputError(f"{p}: prompt file not found")
    try:
        lines = p.read_text(encoding="utf-8").splitlines()
    except UnicodeDecodeError:
        raise InputError(f"{p}: not UTF-8 text") from None
    out = []
    for n, line in enumerate(lines, 1):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        if p.suffix == ".jsonl":
            try:
                line = json.loads(line)["text"]
            except (json.JSONDecodeError, KeyError, TypeError):
                raise InputError(f"{p}:{n}: expected a JSON object with a 'text' field") from None
        out.append(str(line))
    if not out:
        raise InputError(f"{p}: no prompts")
    return out


def _models(models_dir: Path) -> tuple[list[Path], Path | None]:
    from text2behaviour.core.artifacts import read_artifact_metadata

    if not models_dir.is_dir():
        raise InputError(f"{models_dir}: models folder not found")
    tts, voc = [], None
    for p in sorted(models_dir.glob("*.safetensors")):
        kind = read_artifact_metadata(p).get("kind")
        if kind == "tts":
            tts.append(p)
        elif kind == "vocoder" and voc is None:
            voc = p
    if not tts:
        raise InputError(f"{models_dir}: no TTS artifact (*.safetensors of kind tts)")
    return tts, voc


def evaluate_tts(models_dir: str | os.PathLike, prompts_file: str | os.PathLike, out_dir: str | os.PathLike,
                 vocoder: str | None = None, wer: bool | None = None, plots_on: bool = True,
                 log=None, mos: bool | None = None,
                 references: str | os.PathLike | None = None) -> dict[str, Any]:
    """Synthesise every prompt with every TTS model in models_dir (vocoder: the folder's
    vocoder artifact, else Griffin-Lim; or `vocoder` = griffinlim | PATH) and measure.
    wer / mos: None = when pocketsphinx / distillmos is installed; True = required; False = skip.
    references: a folder of recordings (*.wav, a NAME.txt beside one is its transcript for
    WER) measured the same way, so the system's figures have a yardstick."""
    from text2behaviour.evaluation import asr
    from text2behaviour.evaluation import mos as mos_
    from text2behaviour.tts.inference import TTS
    from text2behaviour.vocoder.load import load_vocoder

    prompts = read_prompt_file(prompts_file)
    tts_paths, voc_path = _models(Path(models_dir))
    if wer is None:
        wer = asr.available()
    elif wer and not asr.available():
        raise InputError("--wer needs pocketsphinx: pip install 'text2behaviour[eval]'")
    if mos is None:
        mos = mos_.available()
    elif mos:
        mos_.require("--mos")
    refs = _reference_files(Path(references)) if references is not None else []
    out = ensure_dir(out_dir)
    report: dict[str, Any] = {"prompts_file": str(prompts_file), "prompts": len(prompts), "models": {},
                              "wer_measured": bool(wer), "mos_measured": bool(mos)}
    durs, files = {}, []
    for tp in tts_paths:
        tts = TTS.from_artifact(tp)
        spec = vocoder or (str(voc_path) if voc_path else "griffinlim")
        # Griffin-Lim as the product speaks this voice (its artifact's options: the harmonic sharpening)
        voc = load_vocoder(spec, melspec=tts.melspec, **tts.griffinlim) if is_griffin_lim(spec) else load_vocoder(spec)
        voc.melspec.check_compatible(tts.melspec, f"vocoder {voc.name}", f"TTS {tp.name}")
        items = []
        for i, text in enumerate(prompts):
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                o = tts.synthesize(text)
            wav = voc.vocode_numpy(o.mel) if o.mel.shape[1] else np.zeros(0, np.float32)
            it = {"text": text, "alignment": tm.alignment_health(o.frame_token, o.chunks, o.finished),
                  "durations": tm.duration_stats(o.tokens, o.duration_s),
                  "realisation": tm.realisation(wav, voc.sample_rate, o.tokens)}
            if wer:  # scored against the text as read (normalised: "$5" -> "five dollars"), and as written
                it["ref"], it["ref_raw"] = o.normalized or text, text
                it["hyp"] = asr.transcribe(wav, voc.sample_rate) if wav.size else ""
            if mos:  # dithered (what is compared) and raw (evaluation/mos.py says why)
                it["mos"], it["mos_raw"] = mos_.score_with_raw(wav, voc.sample_rate)
            items.append(it)
            if i == 0 and plots_on:
                png = plots.alignment_plot(o.alignment, out / f"alignment_{tp.stem}.png", f"{tp.stem}: {text[:50]}")
                files.append(png.name)
            if log:
                log(f"{tp.stem}: {i + 1}/{len(prompts)} prompts")
            durs.setdefault(tp.stem, []).extend(t["end"] - t["start"] for t in o.tokens if t["kind"] == "phone")
        report["models"][tp.stem] = {"path": str(tp), "vocoder": voc.name, "summary": tm.summarise(items),
                                     "items": items}
    if refs:
        report["references"] = _measure_references(refs, wer, mos)
    if plots_on:
        files.append(plots.phone_durations({k: np.array(v) for k, v in durs.items()}, out / "phone_durations.png").name)
    report["plots"] = files
    write_json_atomic(out / "report.json", report)
    write_text_atomic(out / "report.md", format_tts_report(report))
    return report


def _reference_files(folder: Path) -> list[Path]:
    if not folder.is_dir():
        raise InputError(f"{folder}: reference folder not found")
    wavs = sorted(folder.glob("*.wav"))
    if not wavs:
        raise InputError(f"{folder}: no *.wav reference recordings")
    return wavs


def _measure_references(wavs: list[Path], wer: bool, mos: bool) -> dict[str, Any]:
    """Per recording: duration, Distill-MOS and (with a NAME.txt transcript) the ASR result."""
    from text2behaviour.core.audio import read_audio
    from text2behaviour.evaluation import asr
    from text2behaviour.evaluation import mos as mos_

    items = []
    for p in wavs:
        wav, sr = read_audio(p)
        it: dict[str, Any] = {"file": p.name, "duration_s": len(wav) / sr}
        if mos:
            it["mos"], it["mos_raw"] = mos_.score_with_raw(wav, sr)
        txt = p.with_suffix(".txt")
        if wer and txt.is_file():
            it["ref"], it["hyp"] = txt.read_text(encoding="utf-8").strip(), asr.transcribe(wav, sr)
        items.append(it)
    summary: dict[str, Any] = {"files": len(items), "mos_mean": tm.mos_mean(items),
                               "mos_raw_mean": tm.mos_mean(items, "mos_raw")}
    scored = [it for it in items if "hyp" in it]
    if scored:
        summary["wer"] = asr.wer([it["ref"] for it in scored], [it["hyp"] for it in scored])
        summary["wer_files"] = len(scored)
    return {"folder": str(wavs[0].parent), "summary": summary, "items": items}


def _f(v, nd: int = 3) -> str:
    return "-" if v is None else f"{v:.{nd}f}"


def format_tts_report(r: dict[str, Any]) -> str:
    lines = ["# TTS evaluation", "", f"{r['prompts']} prompts from `{r['prompts_file']}`.", "",
             "| model | vocoder | stop success | monotonicity | coverage | mean dur (s) | phones/s "
             "| breaths realised | fillers realised | WER | WER raw | Distill-MOS | MOS raw |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for n, m in r["models"].items():
        s = m["summary"]
        lines.append(f"| {n} | {m['vocoder']} | {_f(s['stop_success_rate'])} | {_f(s['monotonicity_mean'])} | "
                     f"{_f(s['coverage_mean'])} | {_f(s['duration_s_mean'], 2)} | {_f(s['phones_per_s_mean'], 1)} | "
                     f"{_f(s['breath_rate'])} ({s['breaths']}) | {_f(s['filler_rate'])} ({s['fillers']}) | "
                     f"{_f(s.get('wer'))} | {_f(s.get('wer_raw'))} | {_f(s.get('mos_mean'), 2)} | "
                     f"{_f(s.get('mos_raw_mean'), 2)} |")
    if r["wer_measured"]:
        lines += ["", "WER: pocketsphinx against the normalised text (what the model was asked to say: "
                  "\"$5\" -> \"five dollars\"); WER raw: against the prompt as written."]
    else:
        lines += ["", "WER not measured (pocketsphinx not installed: pip install 'text2behaviour[eval]')."]
    if not r.get("mos_measured"):
        from text2behaviour.evaluation.mos import INSTALL

        lines += ["", f"Distill-MOS not measured (distillmos not installed: {INSTALL})."]
    else:
        lines += ["", "Distill-MOS: of the waveform with a fixed-seed -85 dBFS dither (the metric marks exact "
                  "digital silence down; docs/evaluation.md); MOS raw: without it."]
    if r.get("models") and r.get("mos_measured"):
        lines += ["", "## Distill-MOS per prompt", "", "| model | prompt | Distill-MOS | raw |", "|---|---|---|---|"]
        lines += [f"| {n} | {it['text'][:60]} | {it['mos']:.2f} | {_f(it.get('mos_raw'), 2)} |"
                  for n, m in r["models"].items() for it in m["items"]]
    if r.get("references"):
        ref = r["references"]
        s = ref["summary"]
        lines += ["", f"## Reference recordings (`{ref['folder']}`)", "",
                  f"{s['files']} files, mean Distill-MOS {_f(s['mos_mean'], 2)} (raw {_f(s.get('mos_raw_mean'), 2)}), "
                  f"WER {_f(s.get('wer'))} ({s.get('wer_files', 0)} with transcripts).", "",
                  "| file | duration (s) | Distill-MOS | ASR |", "|---|---|---|---|"]
        lines += [f"| {it['file']} | {it['duration_s']:.2f} | {_f(it.get('mos'), 2)} | {it.get('hyp', '-')} |"
                  for it in ref["items"]]
    if r.get("plots"):
        lines += ["", "## Plots", ""] + [f"![{p}]({p})" for p in r["plots"]]
    return "\n".join(lines) + "\n"
