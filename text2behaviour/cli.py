"""The `t2b` command line: a thin typer app over the library.

Heavy imports (torch, librosa, models) happen inside commands so `t2b --help` stays fast.
Library errors (core.errors.T2BError) become one line on stderr and a non-zero exit code;
`t2b --debug ...` shows the traceback instead.
"""

from __future__ import annotations

import sys
import traceback
import warnings
from pathlib import Path
from typing import Optional

import typer
from typer.core import TyperGroup

try:  # typer < 0.20 depends on click; newer releases vendor it as typer._click
    from click.exceptions import ClickException, UsageError
except ImportError:  # pragma: no cover - depends on the installed typer
    from typer._click.exceptions import ClickException, UsageError

from text2behaviour import __version__
from text2behaviour.core.errors import T2BError

_STATE = {"debug": False}


class _Group(TyperGroup):
    """Top-level group: turns errors into one-line messages and exit codes."""

    def invoke(self, ctx):
        warnings.showwarning = _one_line_warning
        try:
            return super().invoke(ctx)
        except T2BError as e:
            if _STATE["debug"]:
                traceback.print_exc()  # --debug shows the traceback and keeps the exit code
            typer.echo(f"error: {e}", err=True)
            ctx.exit(e.exit_code)
        except KeyboardInterrupt:
            typer.echo("interrupted", err=True)
            ctx.exit(130)
        except UsageError as e:  # a malformed option or argument: one line, like every other error
            typer.echo(f"error: {e.format_message()} (see t2b {ctx.invoked_subcommand or ''} --help)".replace(" )", ")"),
                       err=True)
            ctx.exit(e.exit_code)
        except (typer.Exit, typer.Abort, ClickException):
            raise
        except Exception as e:  # a bug: still one line (and the traceback with --debug)
            if _STATE["debug"]:
                traceback.print_exc()
            msg = str(e).strip().splitlines()[0] if str(e).strip() else ""
            typer.echo(
                f"internal error: {type(e).__name__}: {msg} (rerun with t2b --debug for the traceback)",
                err=True,
            )
            ctx.exit(70)


def _one_line_warning(message, category, filename, lineno, file=None, line=None) -> None:
    """Warnings (ours and third-party) as one 'warning: ...' line on stderr, no source dump."""
    text = str(message).strip().splitlines()
    typer.echo(f"warning: {text[0] if text else category.__name__}", err=True)


app = typer.Typer(
    cls=_Group,
    name="t2b",
    help="text2behaviour: text to synchronised spontaneous speech (.wav) and gesture (.bvh).",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    rich_markup_mode=None,  # help shows [breath] literally; usage errors are plain click lines
    context_settings={"help_option_names": ["-h", "--help"]},
)
prepare_app = typer.Typer(rich_markup_mode=None, help="Preprocess a corpus into a manifest and cached features.", no_args_is_help=True)
train_app = typer.Typer(rich_markup_mode=None, help="Train a model (checkpointed, resumable).", no_args_is_help=True)
evaluate_app = typer.Typer(rich_markup_mode=None, help="Objective evaluation reports.", no_args_is_help=True)
app.add_typer(prepare_app, name="prepare")
app.add_typer(train_app, name="train")
app.add_typer(evaluate_app, name="evaluate")


def _version(value: bool) -> None:
    if value:
        typer.echo(f"t2b {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    version: bool = typer.Option(False, "--version", callback=_version, is_eager=True, help="Print the version."),
    debug: bool = typer.Option(False, "--debug", help="Show full tracebacks on errors."),
) -> None:
    _STATE["debug"] = debug


# ---------------------------------------------------------------------------- info


@app.command()
def info(json_out: bool = typer.Option(False, "--json", help="Machine-readable output.")) -> None:
    """Versions, threads, external programs and installed models."""
    import json

    from text2behaviour.pipeline.environment import environment_report, format_report

    report = environment_report()
    typer.echo(json.dumps(report, indent=2) if json_out else format_report(report))


# ---------------------------------------------------------------------------- export


@app.command()
def export(
    checkpoint: Path = typer.Argument(..., help="Training checkpoint (ckpt-*.pt) or run folder."),
    output: Path = typer.Option(..., "-o", "--output", help="Release artifact to write (.safetensors)."),
) -> None:
    """Turn a training checkpoint into a self-describing release artifact."""
    from text2behaviour.pipeline.registry import export_checkpoint

    out = export_checkpoint(checkpoint, output)
    typer.echo(f"wrote {out}")


# ---- pipeline


@app.command()
def synth(
    text: Optional[str] = typer.Argument(None, help="Text to speak (markup: [breath], uh, um, [pause=0.5])."),
    output: Path = typer.Option(Path("out"), "-o", "--output", help="Output folder."),
    text_file: Optional[Path] = typer.Option(None, "--text-file", help="Read the text from this file."),
    name: str = typer.Option("utt", "--name", help="Base name of the output files."),
    style: Optional[str] = typer.Option(None, "--style", help="e.g. height=0.8,speed=0.3,radius=0.5,symmetry=0.5"),
    style_units: str = typer.Option("quantile", "--style-units", help="quantile (0-1 of training data) or physical."),
    style_curve: Optional[Path] = typer.Option(None, "--style-curve", help="CSV: time,<control>... (time-varying style)."),
    temperature: float = typer.Option(1.0, "--temperature", help="Gesture sampling temperature (0 = zero latent)."),
    seed: int = typer.Option(0, "--seed"),
    samples: int = typer.Option(1, "--samples", help="Number of gesture samples for the one speech."),
    breaths: str = typer.Option("marked", "--breaths", help="marked | auto | none"),
    fillers: str = typer.Option("marked", "--fillers", help="marked | auto | none"),
    vocoder: str = typer.Option("griffinlim", "--vocoder", help="griffinlim | hifigan | PATH"),
    models: Optional[Path] = typer.Option(None, "--models", help="Folder with tts/vocoder/gesture artifacts."),
    pace: float = typer.Option(1.0, "--pace", help="Speaking-rate factor (>1 faster)."),
    no_video: bool = typer.Option(False, "--no-video", help="Skip the mp4 preview."),
) -> None:
    """Text -> NAME.wav, NAME.bvh, NAME.json and NAME.mp4 (speech and synchronised gesture)."""
    from text2behaviour.core.io import ensure_dir
    from text2behaviour.pipeline.options import check_options, check_values, read_text
    from text2behaviour.pipeline.outputs import safe_name, write_outputs
    from text2behaviour.pipeline.style import parse_style
    from text2behaviour.pipeline.synthesizer import Synthesizer

    text = read_text(text, text_file)
    check_options(breaths, fillers, vocoder, style_units)
    check_values(seed, samples, temperature, pace)
    safe_name(name)
    ensure_dir(output)
    style_values = parse_style(style)
    s = Synthesizer.load(models, vocoder=vocoder)
    res = s.synthesize(
        text, breaths=breaths, fillers=fillers, pace=pace, style=style_values, style_units=style_units,
        style_curve_path=style_curve, temperature=temperature, seed=seed, n_samples=samples,
    )
    rec = write_outputs(res, s, output, name, video=not no_video,
                        extra={"temperature": temperature, "pace": pace, "breaths": breaths, "fillers": fillers, "vocoder": vocoder})
    files = [rec["files"]["wav"], *rec["files"]["bvh"], f"{name}.json"] + ([rec["files"]["mp4"]] if rec["files"]["mp4"] else [])
    typer.echo(f"wrote {', '.join(str(output / f) for f in files)} ({rec['durations']['audio_s']:.2f} s)")


@app.command()
def tts(
    text: Optional[str] = typer.Argument(None, help="Text to speak."),
    output: Path = typer.Option(..., "-o", "--output", help="Output .wav (timings go beside it as .json)."),
    text_file: Optional[Path] = typer.Option(None, "--text-file"),
    breaths: str = typer.Option("marked", "--breaths"),
    fillers: str = typer.Option("marked", "--fillers"),
    vocoder: str = typer.Option("griffinlim", "--vocoder"),
    models: Optional[Path] = typer.Option(None, "--models"),
    pace: float = typer.Option(1.0, "--pace"),
    seed: int = typer.Option(0, "--seed"),
) -> None:
    """Text -> speech (.wav) and token/word timings (.json) only."""
    from text2behaviour.core.errors import InputError
    from text2behaviour.pipeline.options import check_options, check_values, read_text
    from text2behaviour.pipeline.outputs import write_speech
    from text2behaviour.pipeline.synthesizer import Synthesizer

    text = read_text(text, text_file)
    check_options(breaths, fillers, vocoder)
    check_values(seed=seed, pace=pace)
    if output.suffix.lower() != ".wav":
        raise InputError(f"{output}: output must end in .wav")
    s = Synthesizer.load(models, vocoder=vocoder, need=("tts", "vocoder"))
    sp = s.speak(text, breaths=breaths, fillers=fillers, pace=pace, seed=seed)
    write_speech(s, sp, text, output)
    typer.echo(f"wrote {output} and {output.with_suffix('.json')} ({sp.duration_s:.2f} s)")


@app.command("gesture")
def gesture_cmd(
    speech: Path = typer.Argument(..., help="A speech recording (wav/flac/ogg, any sample rate)."),
    output: Path = typer.Option(Path("out"), "-o", "--output", help="Output folder."),
    name: Optional[str] = typer.Option(None, "--name", help="Base name (default: the audio file's stem)."),
    style: Optional[str] = typer.Option(None, "--style"),
    style_units: str = typer.Option("quantile", "--style-units"),
    style_curve: Optional[Path] = typer.Option(None, "--style-curve"),
    temperature: float = typer.Option(1.0, "--temperature"),
    seed: int = typer.Option(0, "--seed"),
    samples: int = typer.Option(1, "--samples"),
    models: Optional[Path] = typer.Option(None, "--models"),
    no_video: bool = typer.Option(False, "--no-video"),
) -> None:
    """Gesture for a natural recording: NAME.bvh (+ NAME.mp4 with the audio, NAME.json)."""
    from text2behaviour.core.audio import read_audio
    from text2behaviour.core.features import num_frames
    from text2behaviour.pipeline.options import check_options, check_values
    from text2behaviour.pipeline.outputs import default_name, safe_name, write_gesture
    from text2behaviour.pipeline.style import parse_style, read_style_curve
    from text2behaviour.pipeline.synthesizer import Synthesizer

    check_values(seed, samples, temperature)
    name = safe_name(name or default_name(speech.stem))
    check_options(style_units=style_units)
    wav, sr = read_audio(speech)
    style_values = parse_style(style)
    s = Synthesizer.load(models, need=("gesture",))
    g = s.gesture_model
    curve = read_style_curve(style_curve, num_frames(len(wav) / sr, g.fps), g.fps) if style_curve else None
    motions = s.gesture(wav, sr, style=style_values, style_units=style_units, style_curve=curve,
                        temperature=temperature, seed=seed, n_samples=samples)
    rec = write_gesture(s, motions, speech, len(wav) / sr, output, name, video=not no_video, extra={
        "style": {"values": style_values, "units": style_units, "curve": str(style_curve) if style_curve else None},
        "temperature": temperature, "seeds": [seed + i for i in range(samples)]})
    typer.echo(f"wrote {', '.join(str(output / p) for p in rec['files']['bvh'])}"
               + (f", {output / rec['files']['mp4']}" if rec["files"]["mp4"] else ""))


@app.command()
def render(
    motion: Path = typer.Argument(..., help="A .bvh file."),
    output: Path = typer.Option(..., "-o", "--output", help="Output .mp4."),
    audio: Optional[Path] = typer.Option(None, "--audio", help="Audio to mux in."),
) -> None:
    """Stick-figure mp4 of a BVH (with audio if given)."""
    from text2behaviour.core.audio import audio_info
    from text2behaviour.core.errors import InputError
    from text2behaviour.gesture.bvh import read_bvh
    from text2behaviour.pipeline.render import render_stick_figure

    if output.suffix.lower() != ".mp4":
        raise InputError(f"{output}: output must end in .mp4")
    if audio is not None:
        audio_info(audio)  # one-line error for a missing or non-audio file
    bvh = read_bvh(motion)
    render_stick_figure(bvh.positions(), bvh.skeleton.parents, bvh.fps, output, audio, title=motion.stem)
    typer.echo(f"wrote {output}")


@app.command()
def batch(
    prompts: Path = typer.Argument(..., help="Prompts: .txt (one per line), .jsonl or .csv (id, text, options)."),
    output: Path = typer.Option(..., "-o", "--output", help="Output folder (resumable: done items are skipped)."),
    vocoder: str = typer.Option("griffinlim", "--vocoder"),
    models: Optional[Path] = typer.Option(None, "--models"),
    no_video: bool = typer.Option(False, "--no-video"),
    seed: int = typer.Option(0, "--seed", help="Default seed for items that set none."),
) -> None:
    """Synthesise every prompt of a file; failures are reported in summary.json, not fatal."""
    from text2behaviour.pipeline.batch import read_prompts, run_batch, synth_item
    from text2behaviour.pipeline.options import check_options
    from text2behaviour.pipeline.synthesizer import Synthesizer

    items = read_prompts(prompts)
    check_options(vocoder=vocoder)
    s = Synthesizer.load(models, vocoder=vocoder)
    summary = run_batch(items, output, synth_item(s, vocoder=vocoder, video=not no_video, seed=seed))
    typer.echo(f"{len(summary['done'])} done, {len(summary['skipped'])} skipped, {len(summary['failed'])} failed; "
               f"see {output / 'summary.json'}")
    for f in summary["failed"]:
        typer.echo(f"failed {f['id']}: {f['error']}", err=True)
    if summary["failed"]:
        raise typer.Exit(1)


@app.command()
def models(
    models_dir: Optional[Path] = typer.Option(None, "--models", help="Extra folder to search."),
    json_out: bool = typer.Option(False, "--json"),
) -> None:
    """Installed and default models, with their cards."""
    import json

    from text2behaviour.pipeline.registry import installed_models

    found = installed_models(models_dir)
    if json_out:
        typer.echo(json.dumps(found, indent=2))
        return
    if not found:
        typer.echo("no models installed")
    for m in found:
        typer.echo(m.get("error") or f"{m['kind']:8s} {m['name']:24s} {m['size_mb']:7.2f} MB  {m['path']}")
        if m.get("card"):
            typer.echo(f"         card: {m['card']}")


@app.command()
def demo(output: Path = typer.Option(Path("demo_out"), "-o", "--output")) -> None:
    """The main job on the shipped default models: one sentence with a breath and fillers."""
    from text2behaviour.pipeline.registry import installed_models

    kinds = {m.get("kind") for m in installed_models()}
    if not {"tts", "gesture"} <= kinds:
        info(json_out=False)
        typer.echo("default models are not installed yet: see recipes/demo/README.md")
        return
    synth(text=DEMO_TEXT, output=output, text_file=None, name="demo", style=None, style_units="quantile",
          style_curve=None, temperature=0.8, seed=0, samples=1, breaths="marked", fillers="marked",
          vocoder="griffinlim", models=None, pace=1.0, no_video=False)


DEMO_TEXT = "So, uh, I was thinking about this the other day. [breath] And, um, it really is quite simple, you know."


# ---- tts


@app.command("text")
def text_cmd(
    text: str = typer.Argument(..., help="Text to read; markup: [breath] [uh] [um] [pause] [pause=0.6]."),
    json_out: bool = typer.Option(False, "--json", help="Print {normalized, tokens} as JSON."),
    breaths: str = typer.Option("marked", help="marked | auto | none"),
    fillers: str = typer.Option("marked", help="marked | auto | none"),
    seed: int = typer.Option(0, help="Seed for automatic breath/filler planning."),
    voice: str = typer.Option("en-us", help="espeak-ng voice."),
) -> None:
    """Show how TEXT will be read: normalised text and tokens (phones, breaths, fillers, pauses)."""
    import json
    import warnings

    from text2behaviour.tts.text.frontend import analyze, format_reading

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        utt = analyze(text, breaths=breaths, fillers=fillers, seed=seed, voice=voice)
    for w in utt.warnings:
        typer.echo(f"warning: {w}", err=True)
    typer.echo(json.dumps(utt.to_json(), ensure_ascii=False) if json_out else format_reading(utt))


@prepare_app.command("tts")
def prepare_tts_cmd(
    corpus: Path = typer.Argument(..., help="LJSpeech-style folder: metadata.csv (id|text[|text]) + wavs/."),
    out: Path = typer.Option(..., "-o", "--out", help="Output folder (manifest.jsonl, mels/, stats.json, symbols.json)."),
    text_column: int = typer.Option(1, help="Column of metadata.csv holding the text (0 = id)."),
    breaths: str = typer.Option("marked", help="marked | auto | none"),
    fillers: str = typer.Option("marked", help="marked | auto | none"),
    voice: str = typer.Option("en-us", help="espeak-ng voice."),
    limit: Optional[int] = typer.Option(None, help="Only the first N utterances."),
    jobs: int = typer.Option(1, "--jobs", "-j", min=1, help="Processes computing mels in parallel."),
) -> None:
    """Preprocess a TTS corpus once: tokens, cached log-mels and statistics (resumable)."""
    from text2behaviour.tts.data import prepare

    summary = prepare(corpus, out, text_column=text_column, breaths=breaths, fillers=fillers, voice=voice, limit=limit,
                      jobs=jobs, log=lambda m: typer.echo(m, err=True))
    typer.echo(
        f"wrote {summary['utterances']} utterances ({summary['hours']:.2f} h, {summary['skipped']} skipped) to {out}"
    )


@train_app.command("tts")
def train_tts_cmd(
    config: Optional[Path] = typer.Option(None, "--config", help="TOML config (model, train, data sections)."),
    data: Path = typer.Option(..., "--data", help="Folder written by `t2b prepare tts`."),
    run: Path = typer.Option(..., "--run", help="Run folder (checkpoints, metrics, eval); resumes if it has checkpoints."),
    overrides: Optional[list[str]] = typer.Option(None, "--set", help="Config override, e.g. train.max_steps=100."),
) -> None:
    """Train the Tacotron-style acoustic model on the core training loop."""
    from text2behaviour.tts.train import train

    res = train(config, data, run, overrides or [])
    typer.echo(f"{res.status} at step {res.step}; checkpoint {res.checkpoint}")


# ---- vocoder


@app.command("vocode")
def vocode_cmd(
    wav_in: Path = typer.Argument(..., help="Recording to resynthesise (any sample rate)."),
    output: Path = typer.Option(..., "-o", "--output", help="Output .wav (at the vocoder's sample rate)."),
    vocoder: str = typer.Option("griffinlim", "--vocoder", help="griffinlim | hifigan | PATH to an artifact"),
    iters: Optional[int] = typer.Option(None, "--iters", help="Griffin-Lim iterations (default 32)."),
) -> None:
    """Copy synthesis: analyse IN.wav to the vocoder's mel and resynthesise it."""
    from text2behaviour.vocoder.load import vocode_file

    r = vocode_file(wav_in, output, vocoder, iters)
    typer.echo(f"wrote {r['output']} ({r['seconds']:.2f} s at {r['sample_rate']} Hz, {r['vocoder']}, RTF {r['rtf']:.3f})")


@train_app.command("vocoder")
def train_vocoder_cmd(
    data: Path = typer.Option(..., "--data", help="Folder of wav/flac files, or NAME.npy + NAME.wav pairs (fine-tuning)."),
    run: Path = typer.Option(..., "--run", help="Run folder (checkpoints, metrics, eval); resumes if it has checkpoints."),
    config: Optional[Path] = typer.Option(None, "--config", help="TOML/JSON config (see docs/vocoder.md)."),
    quick: bool = typer.Option(False, "--quick", help="QUICK MODE: small generator, mel + STFT losses, no GAN (CPU smoke scale)."),
    overrides: Optional[list[str]] = typer.Option(None, "--set", help="Config override, e.g. train.max_steps=100."),
) -> None:
    """Train a HiFi-GAN vocoder on the core training loop (`--quick` for the CPU quick mode)."""
    from text2behaviour.vocoder.train import train_vocoder

    if quick:
        typer.echo("QUICK MODE: generator only, mel + multi-resolution STFT losses (not HiFi-GAN quality)", err=True)
    res = train_vocoder(data, run, config, quick, overrides or [])
    loss = res.last_losses.get("loss")
    typer.echo(f"{res.status} at step {res.step}; loss {loss:.4g}; checkpoint {res.checkpoint}" if loss is not None
               else f"{res.status} at step {res.step}; checkpoint {res.checkpoint}")


# ---- gesture


@app.command("inspect")
def inspect_cmd(
    file: Path = typer.Argument(..., help="A .bvh, an audio file or a .safetensors artifact."),
    json_out: bool = typer.Option(False, "--json", help="Machine-readable output."),
) -> None:
    """Describe a BVH (joints, channels, rotation orders, fps, frames, duration), audio or artifact."""
    import json

    from text2behaviour.gesture.describe import describe_file, format_description

    d = describe_file(file)
    typer.echo(json.dumps(d, indent=2) if json_out else format_description(d))


@prepare_app.command("gesture")
def prepare_gesture_cmd(
    corpus: Path = typer.Argument(..., help="Folder of NAME.bvh + NAME.wav pairs (searched recursively)."),
    out: Path = typer.Option(..., "-o", "--out", help="Output folder (manifest.jsonl, stats.json, cache/)."),
    config: Optional[Path] = typer.Option(None, "--config", help="TOML/JSON data config (fps, mirror, representation, control, style)."),
    overrides: Optional[list[str]] = typer.Option(None, "--set", help="Override, e.g. representation.preset=full."),
) -> None:
    """Preprocess a gesture corpus once: motion features, style features, speech control features."""
    from text2behaviour.core.config import load_config
    from text2behaviour.gesture.data import GestureDataConfig, prepare_gesture

    cfg = load_config(GestureDataConfig, config, overrides or [])
    manifest = prepare_gesture(corpus, out, cfg, log=lambda m: typer.echo(m, err=True))
    n = sum(1 for _ in open(manifest, encoding="utf-8"))
    typer.echo(f"wrote {n} clips to {manifest}")


@train_app.command("gesture")
def train_gesture_cmd(
    data: Path = typer.Option(..., "--data", help="Folder written by `t2b prepare gesture`."),
    run: Path = typer.Option(..., "--run", help="Run folder (checkpoints, metrics); resumes if it has checkpoints."),
    config: Optional[Path] = typer.Option(None, "--config", help="TOML/JSON config (name, window, model, train)."),
    overrides: Optional[list[str]] = typer.Option(None, "--set", help="Override, e.g. train.max_steps=100."),
) -> None:
    """Train the MoGlow gesture model (NLL on random windows) on the core training loop."""
    from text2behaviour.core.config import load_config
    from text2behaviour.gesture.train import GestureTrainConfig, train_gesture

    cfg = load_config(GestureTrainConfig, config, overrides or [])
    res = train_gesture(data, run, cfg)
    loss = res.last_losses.get("loss")
    typer.echo(f"{res.status} at step {res.step}; nll {loss:.4g}; checkpoint {res.checkpoint}" if loss is not None
               else f"{res.status} at step {res.step}; checkpoint {res.checkpoint}")


# ---- evaluation


@train_app.command("fgd")
def train_fgd_cmd(
    data: Path = typer.Option(..., "--data", help="Folder of natural-motion .bvh files (searched recursively)."),
    run: Path = typer.Option(..., "--run", help="Run folder (checkpoints, metrics); resumes if it has checkpoints."),
    config: Optional[Path] = typer.Option(None, "--config", help="TOML/JSON config (model, velocity_weight, train)."),
    overrides: Optional[list[str]] = typer.Option(None, "--set", help="Override, e.g. train.max_steps=500."),
) -> None:
    """Train the Fréchet Gesture Distance autoencoder (export it with `t2b export RUN -o fgd.safetensors`)."""
    from text2behaviour.core.config import load_config
    from text2behaviour.evaluation.fgd import FGDTrainConfig, train_fgd

    res = train_fgd(data, run, load_config(FGDTrainConfig, config, overrides or []))
    typer.echo(f"{res.status} at step {res.step}; loss {res.last_losses.get('loss', float('nan')):.4g}; checkpoint {res.checkpoint}")


@evaluate_app.command("gesture")
def evaluate_gesture_cmd(
    ref: Path = typer.Option(..., "--ref", help="Folder of reference (natural) .bvh files."),
    sys_dirs: list[Path] = typer.Option(..., "--sys", help="Folder of system .bvh files (repeat for several)."),
    output: Path = typer.Option(..., "-o", "--output", help="Report folder (report.md, report.json, *.png)."),
    fgd: Optional[Path] = typer.Option(None, "--fgd", help="FGD model artifact from `t2b train fgd` + export."),
    bin_width: float = typer.Option(0.05, "--bin-width", help="Speed histogram bin (units/frame; GENEA 2020: 0.05)."),
    fps: Optional[float] = typer.Option(None, "--fps", help="Common frame rate (default: the reference's)."),
    json_out: bool = typer.Option(False, "--json", help="Also print the report as JSON."),
) -> None:
    """Jerk, acceleration, speed histograms + Hellinger, FGD, style adherence and diversity vs a reference."""
    import json

    from text2behaviour.evaluation.gesture_report import evaluate_gesture

    r = evaluate_gesture(ref, list(sys_dirs), output, fgd_model=fgd, bin_width=bin_width, fps=fps)
    typer.echo(json.dumps(json.loads((output / "report.json").read_text()), indent=2) if json_out
               else f"wrote {output / 'report.md'} ({len(r['systems']) - 1} systems, {len(r['plots'])} plots)")


@evaluate_app.command("tts")
def evaluate_tts_cmd(
    models: Path = typer.Option(..., "--models", help="Folder with tts*.safetensors (and optionally a vocoder)."),
    prompts: Path = typer.Option(..., "--prompts", help="Prompts: .txt (one a line) or .jsonl ({\"text\": ...})."),
    output: Path = typer.Option(..., "-o", "--output", help="Report folder (report.md, report.json, *.png)."),
    vocoder: Optional[str] = typer.Option(None, "--vocoder", help="griffinlim | PATH (default: the folder's vocoder, else griffinlim)."),
    wer: Optional[bool] = typer.Option(None, "--wer/--no-wer", help="Pocketsphinx WER (default: when installed)."),
    json_out: bool = typer.Option(False, "--json", help="Also print the model summaries as JSON."),
) -> None:
    """Alignment health, durations, breath/filler realisation and (optional) WER over a prompt set."""
    import json

    from text2behaviour.evaluation.tts_report import evaluate_tts

    r = evaluate_tts(models, prompts, output, vocoder=vocoder, wer=wer)
    typer.echo(json.dumps({n: m["summary"] for n, m in r["models"].items()}, indent=2) if json_out
               else f"wrote {output / 'report.md'} ({len(r['models'])} models, {r['prompts']} prompts)")


# ---- corpora


@prepare_app.command("genea")
def prepare_genea_cmd(
    corpus: Path = typer.Argument(..., help="GENEA 2020 / Trinity folder (Audio/, Motion/, Transcripts/)."),
    out: Path = typer.Option(..., "-o", "--out", help="Output: gesture/, speech/ (breath groups), tts/."),
    config: Optional[Path] = typer.Option(None, "--config", help="Gesture data config (recipes/genea2020/gesture_data.toml)."),
    overrides: Optional[list[str]] = typer.Option(None, "--set", help="Gesture data override, e.g. fps=20."),
    workers: int = typer.Option(1, "--workers", help="Processes for the speech segmentation."),
    no_tts: bool = typer.Option(False, "--no-tts", help="Stop after the breath-group corpus (skip t2b prepare tts)."),
) -> None:
    """Gesture manifests and a spontaneous-TTS corpus (breath groups) from one GENEA 2020 copy."""
    from text2behaviour.core.config import load_config
    from text2behaviour.gesture.data import GestureDataConfig
    from text2behaviour.pipeline.corpora import prepare_genea

    cfg = load_config(GestureDataConfig, config, overrides or [])
    s = prepare_genea(corpus, out, cfg, tts=not no_tts, workers=workers, log=lambda m: typer.echo(m, err=True))
    typer.echo(f"{s['recordings']} recordings: {s.get('gesture_clips', 0)} gesture clips, "
               f"{s.get('speech_segments', 0)} breath groups ({s.get('speech_hours', 0):.2f} h) under {out}")


@prepare_app.command("recordings")
def prepare_recordings_cmd(
    corpus: Path = typer.Argument(..., help="Folder of NAME.wav + NAME.json/.tsv (word timings) or NAME.txt (plain)."),
    out: Path = typer.Option(..., "-o", "--out", help="Output: speech/ (breath groups), tts/."),
    workers: int = typer.Option(1, "--workers", help="Processes for segmentation and mels."),
    no_tts: bool = typer.Option(False, "--no-tts", help="Stop after the breath-group corpus (skip t2b prepare tts)."),
) -> None:
    """Long spontaneous recordings -> breath groups of 1-12 s and a TTS corpus (plain .txt
    transcripts are force-aligned with pocketsphinx: pip install 'text2behaviour[eval]')."""
    from text2behaviour.pipeline.corpora import prepare_recordings

    s = prepare_recordings(corpus, out, tts=not no_tts, workers=workers, log=lambda m: typer.echo(m, err=True))
    typer.echo(f"{s['recordings']} recordings: {s['speech_segments']} breath groups ({s['speech_hours']:.2f} h) under {out}")


@prepare_app.command("zeggs")
def prepare_zeggs_cmd(
    corpus: Path = typer.Argument(..., help="Folder of NNN_Style_....bvh + .wav pairs (ZEGGS layout)."),
    out: Path = typer.Option(..., "-o", "--out", help="Output folder (t2b prepare gesture layout + styles.json)."),
    config: Optional[Path] = typer.Option(None, "--config", help="Gesture data config (recipes/zeggs/gesture_data.toml)."),
    overrides: Optional[list[str]] = typer.Option(None, "--set", help="Gesture data override."),
    pattern: str = typer.Option(r"^\d+_([A-Za-z]+)_", "--label-pattern", help="Regex whose group 1 is the style label."),
) -> None:
    """A ZEGGS-style corpus (style label in each file name) -> gesture manifests with style labels."""
    from text2behaviour.core.config import load_config
    from text2behaviour.gesture.data import GestureDataConfig
    from text2behaviour.pipeline.corpora import prepare_zeggs

    cfg = load_config(GestureDataConfig, config, overrides or [])
    s = prepare_zeggs(corpus, out, cfg, pattern=pattern, log=lambda m: typer.echo(m, err=True))
    typer.echo(f"wrote {s['clips']} clips in {len(s['styles'])} styles ({', '.join(sorted(s['styles']))}) to {out}")


def main() -> None:
    """Console-script entry point."""
    if "--debug" in sys.argv[1:2]:
        _STATE["debug"] = True
    app()


if __name__ == "__main__":  # pragma: no cover
    main()
