"""Training and export: train tts | vocoder | gesture | fgd, and export."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from text2behaviour.cli import params
from text2behaviour.cli.app import app, echo_result, train_app


@train_app.command("tts")
def train_tts_cmd(
    config: Optional[Path] = typer.Option(None, "--config", help="TOML config (model, train, data sections)."),
    data: Path = typer.Option(..., "--data", help="Folder written by `t2b prepare tts`."),
    run: params.Run = ...,
    overrides: params.Overrides = None,
) -> None:
    """Train the Tacotron-style acoustic model on the core training loop."""
    from text2behaviour.tts.train import train

    echo_result(train(config, data, run, overrides or []), loss_name="loss")


@train_app.command("vocoder")
def train_vocoder_cmd(
    data: Path = typer.Option(
        ..., "--data", help="Folder of wav/flac files, or NAME.npy + NAME.wav pairs (fine-tuning)."),
    run: params.Run = ...,
    config: Optional[Path] = typer.Option(None, "--config", help="TOML/JSON config (see docs/vocoder.md)."),
    quick: bool = typer.Option(
        False, "--quick", help="QUICK MODE: small generator, mel + STFT losses, no GAN (CPU smoke scale)."),
    overrides: params.Overrides = None,
) -> None:
    """Train a HiFi-GAN vocoder on the core training loop (`--quick` for the CPU quick mode)."""
    from text2behaviour.vocoder.train import train

    if quick:
        typer.echo("QUICK MODE: generator only, mel + multi-resolution STFT losses (not HiFi-GAN quality)",
                   err=True)
    echo_result(train(config, data, run, (overrides or []) + (["quick=true"] if quick else [])))


@train_app.command("gesture")
def train_gesture_cmd(
    data: Path = typer.Option(..., "--data", help="Folder written by `t2b prepare gesture`."),
    run: params.Run = ...,
    config: Optional[Path] = typer.Option(
        None, "--config", help="TOML/JSON config (name, window, model, train)."),
    overrides: params.Overrides = None,
) -> None:
    """Train the MoGlow gesture model (NLL on random windows) on the core training loop."""
    from text2behaviour.gesture.train import train

    echo_result(train(config, data, run, overrides or []), "nll")


@train_app.command("fgd")
def train_fgd_cmd(
    data: Path = typer.Option(..., "--data", help="Folder of natural-motion .bvh files (searched recursively)."),
    run: params.Run = ...,
    config: Optional[Path] = typer.Option(
        None, "--config", help="TOML/JSON config (model, velocity_weight, train)."),
    overrides: params.Overrides = None,
) -> None:
    """Train the Fréchet Gesture Distance autoencoder (export it with `t2b export RUN -o fgd.safetensors`)."""
    from text2behaviour.evaluation.fgd import train

    echo_result(train(config, data, run, overrides or []))


@app.command()
def export(
    checkpoint: Path = typer.Argument(..., help="Training checkpoint (ckpt-*.pt) or run folder."),
    output: Path = typer.Option(..., "-o", "--output", help="Release artifact to write (.safetensors)."),
    voice: str | None = typer.Option(None, "--voice", help="A TTS model's voice name (default: its config's)."),
    half: bool = typer.Option(False, "--half", help="Store the float weights as float16 (half the file; "
                              "loaded as float32)."),
    average: int = typer.Option(1, "--average", help="Export the mean weights of this checkpoint and the N - 1 "
                                "before it in its run folder."),
) -> None:
    """Turn a training checkpoint into a self-describing release artifact."""
    from text2behaviour.pipeline.registry import export_checkpoint

    out = export_checkpoint(checkpoint, output, voice=voice, half=half, average=average)
    typer.echo(f"wrote {out}")
