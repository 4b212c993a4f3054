"""Synthesis commands: synth, tts, gesture, batch and demo."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from text2behaviour.cli import params
from text2behaviour.cli.app import app

DEMO_TEXT = ("So, uh, I was thinking about this the other day. [breath] And, um, it really is quite simple, "
             "you know.")


def run_synth(text: str, output: Path, name: str, opts, models: Optional[Path] = None, quiet: bool = True,
              text_file: Optional[Path] = None) -> None:
    """Text -> NAME.wav/.bvh/.json/.mp4 in `output` with SynthesisOptions `opts`; one summary line
    (and progress on a terminal unless `quiet`). An output that is `text_file` or the style
    curve is refused before anything is synthesised."""
    from text2behaviour.core.io import ensure_dir
    from text2behaviour.pipeline.outputs import refuse_overwriting_inputs, safe_name, write_outputs
    from text2behaviour.pipeline.preview import start_preview
    from text2behaviour.pipeline.synthesizer import Synthesizer

    safe_name(name)
    ensure_dir(output)
    refuse_overwriting_inputs(output, name, opts, text_file=text_file)
    s = Synthesizer.load(models, vocoder=opts.vocoder, voice=opts.voice)
    shown = params.progress(quiet)
    with start_preview(s, opts, output) as preview:  # ffmpeg's start-up beside the synthesis
        res = s.synthesize(text, opts, progress=shown)
        if shown is not None and opts.video:
            shown("rendering the mp4 preview")
        rec = write_outputs(res, s, output, name, preview)
    params.done(shown)
    f = rec["files"]
    files = [f["wav"], *f["bvh"], *f.get("glb", []), f"{name}.json"] + ([f["mp4"]] if f["mp4"] else [])
    typer.echo(f"wrote {', '.join(str(output / p) for p in files)} ({rec['duration_s']:.2f} s)")


@app.command()
def synth(
    text: Optional[str] = typer.Argument(
        None, help="Text to speak (markup: [breath], uh, um, [pause=0.5]; SSML <break time=...>, <prosody rate=...>)."),
    output: params.Output = Path("out"),
    text_file: params.TextFile = None,
    name: str = typer.Option("utt", "--name", help="Base name of the output files."),
    style: params.Style = None,
    style_units: params.StyleUnits = "quantile",
    style_curve: params.StyleCurve = None,
    temperature: params.Temperature = None,
    smoothing: params.Smoothing = None,
    speech_timing: params.SpeechTiming = None,
    seed: params.Seed = 0,
    samples: params.Samples = 1,
    breaths: params.Breaths = "marked",
    fillers: params.Fillers = "marked",
    vocoder: params.Vocoder = "griffinlim",
    models: params.Models = None,
    pace: params.Pace = 1.0,
    no_video: params.NoVideo = False,
    video_size: params.VideoSize = 480,
    fps: params.Fps = None,
    lipsync: params.Lipsync = None,
    voice: params.Voice = None,
    glb: params.Glb = False,
    to: params.Rig = None,
    rig_map: params.RigMap = None,
    quiet: params.Quiet = False,
    threads: params.Threads = None,
) -> None:
    """Text -> NAME.wav, NAME.bvh, NAME.json and NAME.mp4 (speech and synchronised gesture).
    TEXT "-" reads the text from stdin."""
    from text2behaviour.pipeline.threads import use_threads

    use_threads(threads)
    from text2behaviour.pipeline.options import read_text

    text = read_text(params.stdin_text(text), text_file)
    opts = params.synthesis_options(
        style=style, style_units=style_units, style_curve=style_curve, temperature=temperature, smoothing=smoothing,
        speech_timing=speech_timing,
        seed=seed, samples=samples, breaths=breaths, fillers=fillers, vocoder=vocoder, pace=pace, no_video=no_video,
        video_size=video_size, fps=fps, lipsync=lipsync, voice=voice, glb=glb, rig=to, rig_map=rig_map)
    run_synth(text, output, name, opts, models, quiet, text_file)


@app.command()
def tts(
    text: Optional[str] = typer.Argument(None, help="Text to speak."),
    output: Path = typer.Option(..., "-o", "--output",
                                help="Output .wav (timings go beside it as .json); - writes the wav to stdout."),
    text_file: params.TextFile = None,
    breaths: params.Breaths = "marked",
    fillers: params.Fillers = "marked",
    vocoder: params.Vocoder = "griffinlim",
    models: params.Models = None,
    pace: params.Pace = 1.0,
    seed: params.Seed = 0,
    voice: params.Voice = None,
    quiet: params.Quiet = False,
    threads: params.Threads = None,
) -> None:
    """Text -> speech (.wav) and token/word timings (.json) only. TEXT "-" reads stdin;
    -o - writes the wav (16-bit PCM) to stdout and no timings."""
    import sys

    from text2behaviour.core.audio import wav_bytes
    from text2behaviour.pipeline.threads import use_threads

    use_threads(threads)
    from text2behaviour.core.errors import InputError
    from text2behaviour.pipeline.options import read_text
    from text2behaviour.pipeline.outputs import write_speech
    from text2behaviour.pipeline.synthesizer import Synthesizer

    text = read_text(params.stdin_text(text), text_file)
    opts = params.synthesis_options(breaths=breaths, fillers=fillers, vocoder=vocoder, pace=pace, seed=seed,
                                    voice=voice)
    to_stdout = str(output) == "-"
    if to_stdout and sys.stdout.isatty():
        raise InputError("-o -: refusing to write a wav to the terminal; redirect stdout to a file or a pipe")
    if not to_stdout and output.suffix.lower() != ".wav":
        raise InputError(f"{output}: output must end in .wav")
    if not to_stdout:
        from text2behaviour.core.io import refuse_overwrite

        refuse_overwrite([output, output.with_suffix(".json")], {"text file": text_file})
    s = Synthesizer.load(models, vocoder=opts.vocoder, need=("tts", "vocoder"), voice=opts.voice)
    shown = params.progress(quiet)
    sp = s.speak(text, opts, progress=shown)
    params.done(shown)
    if to_stdout:
        sys.stdout.buffer.write(wav_bytes(sp.wav, sp.sample_rate, where="stdout"))
        sys.stdout.buffer.flush()
        typer.echo(f"wrote {sp.duration_s:.2f} s of wav to stdout", err=True)
        return
    write_speech(s, sp, text, output, opts)
    typer.echo(f"wrote {output} and {output.with_suffix('.json')} ({sp.duration_s:.2f} s)")


@app.command("gesture")
def gesture_cmd(
    speech: str = typer.Argument(..., help="A recording (wav/flac/ogg, any sample rate), a folder of them, "
                                           "or a quoted glob such as 'data/**/*.wav'."),
    output: params.Output = Path("out"),
    name: Optional[str] = typer.Option(None, "--name", help="Base name (one recording; default: its file stem)."),
    transcript: Optional[str] = typer.Option(
        None, "--transcript", help="What the recording says (one recording): its forced alignment gives "
                                   "tokens, words and visemes in NAME.json (pocketsphinx)."),
    lipsync: params.Lipsync = None,
    style: params.Style = None,
    style_units: params.StyleUnits = "quantile",
    style_curve: params.StyleCurve = None,
    temperature: params.Temperature = None,
    smoothing: params.Smoothing = None,
    speech_timing: params.SpeechTiming = None,
    seed: params.Seed = 0,
    samples: params.Samples = 1,
    models: params.Models = None,
    no_video: params.NoVideo = False,
    video_size: params.VideoSize = 480,
    fps: params.Fps = None,
    glb: params.Glb = False,
    to: params.Rig = None,
    rig_map: params.RigMap = None,
    threads: params.Threads = None,
) -> None:
    """Gesture for natural speech: NAME.bvh (+ NAME_2.bvh ...), NAME.mp4 with the audio and NAME.json
    (style, seeds, frame counts, models, options; written last) per recording; a folder or glob runs like
    `t2b batch` (resumable: a recording whose NAME.json exists is skipped; summary.json)."""
    from text2behaviour.pipeline.threads import use_threads

    use_threads(threads)
    from text2behaviour.core.errors import InputError
    from text2behaviour.pipeline.gesture_batch import gesture_inputs, gesture_item, is_many
    from text2behaviour.pipeline.synthesizer import Synthesizer

    opts = params.synthesis_options(style=style, style_units=style_units, style_curve=style_curve,
                                    temperature=temperature, smoothing=smoothing,
                                    speech_timing=speech_timing, seed=seed, samples=samples,
                                    no_video=no_video, video_size=video_size, fps=fps, lipsync=lipsync, glb=glb,
                                    rig=to, rig_map=rig_map)
    many = is_many(speech)
    if many and name is not None:
        raise InputError("--name is for one recording; a folder or glob names each output after its recording")
    if many and transcript is not None:
        raise InputError("--transcript is for one recording, not a folder or glob")
    if lipsync is not None and transcript is None:
        raise InputError("--lipsync needs --transcript for a recording (its visemes come from the transcript's "
                         "forced alignment)")
    if transcript is not None:
        from text2behaviour.pipeline.options import check_text

        if not check_text(transcript, "--transcript").strip():
            raise InputError("--transcript is empty")
    items = gesture_inputs(speech)
    if not many:
        from text2behaviour.core.audio import audio_info
        from text2behaviour.core.io import ensure_dir
        from text2behaviour.pipeline.outputs import default_name, refuse_overwriting_inputs, safe_name

        audio_info(items[0]["audio"])  # one-line error for a non-audio file before the model loads
        items[0]["id"] = safe_name(name or default_name(Path(speech).stem))
        if transcript is not None:
            items[0]["transcript"] = transcript
        ensure_dir(output)  # before the sampling (and the preview's ffmpeg, started beside it)
        refuse_overwriting_inputs(output, items[0]["id"], opts, wav=False, recording=items[0]["audio"])
    s = Synthesizer.load(models, need=("gesture",))
    job = gesture_item(s, opts)
    if not many:
        rec = job(items[0], Path(output))
        files = [*rec["files"]["bvh"], *rec["files"].get("glb", []),
                 *([rec["files"]["mp4"]] if rec["files"]["mp4"] else []),
                 f"{items[0]['id']}.json"]
        typer.echo(f"wrote {', '.join(str(output / p) for p in files)}")
        return
    from text2behaviour.pipeline.batch import run_batch

    _report(run_batch(items, output, job, samples=opts.samples), output)


def _report(summary, output: Path, name: str = "summary.json") -> None:
    """The closing lines of a batch run; exit code 1 when an item failed."""
    remade = f" ({len(summary['remade'])} remade: text, options, seed or models changed)" if summary.get("remade") \
        else ""
    typer.echo(f"{len(summary['done'])} done{remade}, {len(summary['skipped'])} skipped, "
               f"{len(summary['failed'])} failed; see {output / name}")
    for f in summary["failed"]:
        typer.echo(f"failed {f['id']}: {f['error']}", err=True)
    if summary["failed"]:
        raise typer.Exit(1)


@app.command()
def batch(
    prompts: Path = typer.Argument(
        ..., help="Prompts: .txt (one per line), .jsonl or .csv (id, text, options); - reads JSONL from stdin."),
    output: Path = typer.Option(..., "-o", "--output", help="Output folder (resumable: done items are skipped)."),
    style: params.Style = None,
    style_units: params.StyleUnits = "quantile",
    style_curve: params.StyleCurve = None,
    temperature: params.Temperature = None,
    smoothing: params.Smoothing = None,
    speech_timing: params.SpeechTiming = None,
    seed: int = typer.Option(0, "--seed", help="Base of the per-item seeds: an item without its own seed uses "
                                               "(seed + CRC-32 of its id) mod 2^31."),
    samples: params.Samples = 1,
    breaths: params.Breaths = "marked",
    fillers: params.Fillers = "marked",
    vocoder: params.Vocoder = "griffinlim",
    models: params.Models = None,
    pace: params.Pace = 1.0,
    no_video: params.NoVideo = False,
    video_size: params.VideoSize = 480,
    fps: params.Fps = None,
    lipsync: params.Lipsync = None,
    voice: params.Voice = None,
    glb: params.Glb = False,
    to: params.Rig = None,
    rig_map: params.RigMap = None,
    threads: params.Threads = None,
    jobs: params.Jobs = 1,
    force: bool = typer.Option(False, "--force", help="Remake every item, also those done with the same inputs."),
    shard: Optional[str] = typer.Option(
        None, "--shard", help="K/N: run shard K of N only (by a hash of each item id; summary-K-of-N.json; "
                              "join the shards' summaries with t2b batch-join)."),
    ray: Optional[str] = typer.Option(
        None, "--ray", help="Run the items on Ray actors (pip install 'text2behaviour[ray]'): local (a Ray started "
                            "for this run), auto (this machine's cluster) or a cluster address; --jobs N actors "
                            "(default: one per CPU of the cluster)."),
    ctx: typer.Context = None,
) -> None:
    """Synthesise every prompt of a file; the options here are defaults that an item's own
    options override. Failures are reported in summary.json, not fatal. A rerun skips an item
    whose outputs were made from the same text, options, seed and models, and remakes the rest."""
    import sys

    from text2behaviour.pipeline.batch import (
        BatchWorker,
        parse_prompts,
        parse_shard,
        read_prompts,
        run_batch,
        summary_name,
        synth_item,
    )
    from text2behaviour.pipeline.threads import use_threads

    part = parse_shard(shard) if shard is not None else None  # a bad K/N fails before the prompts are read
    if ray is not None:  # no Ray, or a bad address: one line before the prompts are read
        from text2behaviour.pipeline.batch_ray import check_address, import_ray

        import_ray()
        ray = check_address(ray)
    items = parse_prompts(sys.stdin.read(), ".jsonl", "<stdin>") if str(prompts) == "-" else read_prompts(prompts)
    opts = params.synthesis_options(
        style=style, style_units=style_units, style_curve=style_curve, temperature=temperature, smoothing=smoothing,
        speech_timing=speech_timing,
        seed=seed, samples=samples, breaths=breaths, fillers=fillers, vocoder=vocoder, pace=pace, no_video=no_video,
        video_size=video_size, fps=fps, lipsync=lipsync, voice=voice, glb=glb, rig=to, rig_map=rig_map)
    if opts.voice is not None and ray is None:  # as with --jobs 1: an unknown voice is one line before any worker
        from text2behaviour.core.model_lookup import find_tts

        find_tts(opts.voice, models)
    if jobs > 1 or ray is not None:  # the workers load the models; this process only hands out items
        worker = BatchWorker(str(models) if models else None, opts, threads, force)
        if ray is not None and ctx is not None and ctx.get_parameter_source("jobs").name == "DEFAULT":
            jobs = 0  # one actor per CPU of the cluster
        _report(run_batch(items, output, jobs=jobs, worker=worker, digests=True, shard=part, ray=ray), output,
                summary_name(part))
        return
    from text2behaviour.pipeline.synthesizer import Synthesizer

    use_threads(threads)
    s = Synthesizer.load(models, vocoder=opts.vocoder, voice=opts.voice)
    _report(run_batch(items, output, synth_item(s, opts, force), samples=opts.samples, digests=True, shard=part),
            output, summary_name(part))


@app.command("batch-join")
def batch_join(
    summaries: list[Path] = typer.Argument(
        ..., help="The shards' summary-K-of-N.json files, or folders holding them."),
    output: Optional[Path] = typer.Option(
        None, "-o", "--output", help="The joined summary (default: summary.json beside the shards' summaries, "
                                     "when they are all in one folder)."),
) -> None:
    """Join the summaries of the N shards of one `t2b batch --shard K/N` run into the summary
    of the whole run (items in file order, as an unsharded run lists them)."""
    from text2behaviour.core.errors import InputError
    from text2behaviour.core.io import write_json_atomic
    from text2behaviour.pipeline.batch import join_summaries

    joined = join_summaries(summaries)
    if output is None:
        folders = {(p if p.is_dir() else p.parent).resolve() for p in summaries}
        if len(folders) != 1:
            raise InputError("the shards' summaries are in several folders: say where the joined one goes with -o FILE")
        output = folders.pop() / "summary.json"
    elif output.is_dir():
        output = output / "summary.json"
    write_json_atomic(output, joined)
    if joined["interrupted"]:
        typer.echo("warning: a shard was interrupted; rerun it and join again", err=True)
    _report(joined, output.parent, output.name)


@app.command()
def demo(output: Path = typer.Option(Path("demo_out"), "-o", "--output")) -> None:
    """The main job on the shipped default models: one sentence with a breath and fillers."""
    from text2behaviour.pipeline.threads import use_threads

    use_threads(None)
    from text2behaviour.pipeline.environment import environment_report, format_report
    from text2behaviour.pipeline.registry import installed_models

    kinds = {m.get("kind") for m in installed_models()}
    if not {"tts", "gesture"} <= kinds:
        typer.echo(format_report(environment_report()))
        typer.echo("default models are not installed yet: see recipes/demo/README.md")
        return
    run_synth(DEMO_TEXT, output, "demo", params.synthesis_options(), quiet=False)
