"""Corpus preprocessing: prepare tts | vocoder-pairs | gesture | genea | recordings | zeggs."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from text2behaviour.cli import params
from text2behaviour.cli.app import log, prepare_app


def _gesture_data_config(config: Optional[Path], overrides: Optional[list[str]]):
    from text2behaviour.core.config import load_config
    from text2behaviour.gesture.data import GestureDataConfig

    return load_config(GestureDataConfig, config, overrides or [])


@prepare_app.command("tts")
def prepare_tts_cmd(
    corpus: Path = typer.Argument(..., help="LJSpeech-style folder: metadata.csv (id|text[|text]) + wavs/."),
    out: Path = typer.Option(..., "-o", "--out", help="Output folder (manifest.jsonl, mels/, stats.json, "
                                                       "symbols.json)."),
    text_column: int = typer.Option(1, help="Column of metadata.csv holding the text (0 = id)."),
    breaths: params.Breaths = "marked",
    fillers: params.Fillers = "marked",
    voice: params.EspeakVoice = "en-us",
    limit: Optional[int] = typer.Option(None, help="Only the first N utterances."),
    jobs: int = typer.Option(1, "--jobs", "-j", min=1, help="Processes computing mels in parallel."),
    n_mels: int = typer.Option(80, "--n-mels", help="Mel bands of the log-mels (the MelSpec the TTS will "
                                                  "predict and Griffin-Lim invert; 256: docs/DECISIONS.md)."),
    pitch: bool = typer.Option(True, "--pitch/--no-pitch", help="Also each mel frame's F0 (pitch/), for a TTS "
                                                                "with the explicit pitch path (model.pitch)."),
) -> None:
    """Preprocess a TTS corpus once: tokens, cached log-mels, pitch and statistics (resumable)."""
    from text2behaviour.core.features import MelSpec
    from text2behaviour.tts.data import prepare

    summary = prepare(corpus, out, text_column=text_column, breaths=breaths, fillers=fillers, voice=voice,
                      limit=limit, jobs=jobs, log=log, melspec=MelSpec(n_mels=n_mels), pitch=pitch)
    typer.echo(
        f"wrote {summary['utterances']} utterances ({summary['hours']:.2f} h, {summary['skipped']} skipped) to {out}"
    )


@prepare_app.command("vocoder-pairs")
def prepare_vocoder_pairs_cmd(
    prepared: Path = typer.Argument(..., help="A prepared TTS folder (`t2b prepare tts`) of the corpus."),
    corpus: Path = typer.Option(..., "--corpus", help="The corpus it was prepared from (metadata.csv + wavs/)."),
    model: Path = typer.Option(..., "--model", help="TTS artifact (.safetensors) whose mels the vocoder will meet."),
    out: Path = typer.Option(..., "-o", "--out", help="Output folder of NAME.npy + NAME.wav pairs."),
    limit: Optional[int] = typer.Option(None, min=1, help="Only the first N utterances."),
    batch_size: int = typer.Option(8, "--batch-size", min=1, help="Utterances per forward pass."),
    prior_sigma: float = typer.Option(0.1, "--prior-sigma", min=0.0,
                                      help="Alignment prior of the durations model (0 = none; training's value)."),
) -> None:
    """Ground-truth-aligned TTS mels for vocoder fine-tuning: the TTS teacher-forced on each
    recording, written as NAME.npy (its predicted mel) beside NAME.wav (resumable)."""
    from text2behaviour.tts.inference import TTS
    from text2behaviour.tts.teacher_forced import write_vocoder_pairs

    tts = TTS.from_artifact(model, engine="torch")  # teacher forcing runs the training forward pass
    tts.path = str(model)
    s = write_vocoder_pairs(tts, prepared, corpus, out, batch_size=batch_size, limit=limit,
                            prior_sigma=prior_sigma, log=log)
    l1 = "" if s["mel_l1"] is None else f", mel L1 to the real mels {s['mel_l1']:.3f}"
    typer.echo(f"wrote {s['written']} pairs ({s['skipped_existing']} already there{l1}) to {out}")


@prepare_app.command("gesture")
def prepare_gesture_cmd(
    corpus: Path = typer.Argument(..., help="Folder of NAME.bvh + NAME.wav pairs (searched recursively)."),
    out: Path = typer.Option(..., "-o", "--out", help="Output folder (manifest.jsonl, stats.json, cache/)."),
    config: Optional[Path] = typer.Option(
        None, "--config", help="TOML/JSON data config (fps, mirror, representation, control, style)."),
    overrides: params.Overrides = None,
) -> None:
    """Preprocess a gesture corpus once: motion features, style features, speech control features."""
    from text2behaviour.gesture.data import prepare_gesture

    manifest = prepare_gesture(corpus, out, _gesture_data_config(config, overrides), log=log)
    n = sum(1 for _ in open(manifest, encoding="utf-8"))
    typer.echo(f"wrote {n} clips to {manifest}")


@prepare_app.command("genea")
def prepare_genea_cmd(
    corpus: Path = typer.Argument(..., help="GENEA 2020 / Trinity folder (Audio/, Motion/, Transcripts/)."),
    out: Path = typer.Option(..., "-o", "--out", help="Output: gesture/, speech/ (breath groups), tts/."),
    config: Optional[Path] = typer.Option(
        None, "--config", help="Gesture data config (recipes/genea2020/gesture_data.toml)."),
    overrides: params.Overrides = None,
    workers: params.Workers = 1,
    no_tts: params.NoTTS = False,
) -> None:
    """Gesture manifests and a spontaneous-TTS corpus (breath groups) from one GENEA 2020 copy."""
    from text2behaviour.pipeline.corpora import prepare_genea

    cfg = _gesture_data_config(config, overrides)
    s = prepare_genea(corpus, out, cfg, tts=not no_tts, workers=workers, log=log)
    typer.echo(f"{s['recordings']} recordings: {s.get('gesture_clips', 0)} gesture clips, "
               f"{s.get('speech_segments', 0)} breath groups ({s.get('speech_hours', 0):.2f} h) under {out}")


@prepare_app.command("recordings")
def prepare_recordings_cmd(
    corpus: Path = typer.Argument(
        ..., help="Folder of NAME.wav + NAME.json/.tsv (word timings) or NAME.txt (plain)."),
    out: Path = typer.Option(..., "-o", "--out", help="Output: speech/ (breath groups), tts/."),
    workers: params.Workers = 1,
    no_tts: params.NoTTS = False,
) -> None:
    """Long spontaneous recordings -> breath groups of 1-12 s and a TTS corpus (plain .txt
    transcripts are force-aligned with pocketsphinx: pip install 'text2behaviour[eval]')."""
    from text2behaviour.pipeline.corpora import prepare_recordings

    s = prepare_recordings(corpus, out, tts=not no_tts, workers=workers, log=log)
    typer.echo(f"{s['recordings']} recordings: {s['speech_segments']} breath groups "
               f"({s['speech_hours']:.2f} h) under {out}")


@prepare_app.command("zeggs")
def prepare_zeggs_cmd(
    corpus: Path = typer.Argument(..., help="Folder of NNN_Style_....bvh + .wav pairs (ZEGGS layout)."),
    out: Path = typer.Option(..., "-o", "--out", help="Output folder (t2b prepare gesture layout + styles.json)."),
    config: Optional[Path] = typer.Option(
        None, "--config", help="Gesture data config (recipes/zeggs/gesture_data.toml)."),
    overrides: params.Overrides = None,
    pattern: str = typer.Option(r"^\d+_([A-Za-z]+)_", "--label-pattern",
                                help="Regex whose group 1 is the style label."),
) -> None:
    """A ZEGGS-style corpus (style label in each file name) -> gesture manifests with style labels."""
    from text2behaviour.pipeline.corpora import prepare_zeggs

    cfg = _gesture_data_config(config, overrides)
    s = prepare_zeggs(corpus, out, cfg, pattern=pattern, log=log)
    typer.echo(f"wrote {s['clips']} clips in {len(s['styles'])} styles ({', '.join(sorted(s['styles']))}) to {out}")
