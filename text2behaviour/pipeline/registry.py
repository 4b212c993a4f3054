"""Installed models (found by core.model_lookup.model_dirs/find_model) and which module exports
each checkpoint kind."""

from __future__ import annotations

import importlib
import json
import os
from pathlib import Path

from text2behaviour.core.artifacts import artifact_step, read_artifact_metadata
from text2behaviour.core.checkpoints import latest_checkpoint, list_checkpoints, load_checkpoint
from text2behaviour.core.errors import ArtifactError, InputError
from text2behaviour.core.io import refuse_overwrite
from text2behaviour.core.model_lookup import artifact_voice, check_models_dir, check_voice_name, find_model, model_dirs

__all__ = ["EXPORTERS", "model_dirs", "find_model", "installed_models", "export_checkpoint"]

# kind -> "module:function(state: dict, out: Path) -> Path"
EXPORTERS = {
    "tts": "text2behaviour.tts.train:export_checkpoint",
    "vocoder": "text2behaviour.vocoder.train:export_checkpoint",
    "gesture": "text2behaviour.gesture.train:export_checkpoint",
    "fgd": "text2behaviour.evaluation.fgd:export_checkpoint",
}
SYNTH_KINDS = ("tts", "gesture")  # the model kinds `t2b synth` loads by default


def installed_models(extra: str | os.PathLike | None = None) -> list[dict]:
    """One dict per readable artifact found in model_dirs(): path, kind, name, size, and
    `default`: True for the TTS and gesture models `t2b synth` loads (core.model_lookup.find_model)."""
    check_models_dir(extra)
    defaults = set()
    for kind in SYNTH_KINDS:
        try:
            defaults.add(str(find_model(kind, extra)))
        except ArtifactError:
            pass
    out = []
    for d in model_dirs(extra):
        if not d.is_dir():
            continue
        for p in sorted(d.glob("*.safetensors")):
            try:
                meta = read_artifact_metadata(p)
            except ArtifactError as e:
                out.append({"path": str(p), "error": str(e)})
                continue
            except Exception as e:  # an unreadable file is listed with its error, never fatal to the listing
                out.append({"path": str(p), "error": f"{p}: unreadable ({type(e).__name__}: {e})"})
                continue
            card = d / "MODEL_CARD.md"
            out.append(
                {
                    "path": str(p),
                    "kind": meta["kind"],
                    "name": str(meta.get("name", p.stem)),
                    "size_mb": round(p.stat().st_size / 1e6, 2),
                    "package_version": meta["package_version"],
                    "step": artifact_step(meta),
                    "card": str(card) if card.is_file() else None,
                    "default": meta["kind"] in SYNTH_KINDS and str(p) in defaults,
                    # the voices `--voice NAME` selects this model with (one per TTS artifact)
                    **({"voices": [artifact_voice(meta, p)]} if meta["kind"] == "tts" else {}),
                }
            )
    return out


def _resolve(spec: str):
    mod, fn = spec.split(":")
    return getattr(importlib.import_module(mod), fn)


def export_checkpoint(checkpoint: str | os.PathLike, output: str | os.PathLike, voice: str | None = None,
                      half: bool = False, average: int = 1) -> Path:
    """Checkpoint file (or a run folder: its newest checkpoint) -> release artifact. `voice` names
    a TTS artifact's voice (`--voice NAME`), instead of the one its training config gave; `half`
    stores its float weights as float16; `average` N > 1 exports the mean of the weights of that
    checkpoint and the N - 1 before it in its folder (their steps recorded as `averaged_steps`)."""
    out, steps = _export(checkpoint, output, voice, average)
    if half or len(steps) > 1:
        from text2behaviour.core.artifacts import rewrite_artifact

        rewrite_artifact(out, half=half, **({"averaged_steps": steps} if len(steps) > 1 else {}))
    return out


def _export(checkpoint: str | os.PathLike, output: str | os.PathLike, voice: str | None,
            average: int) -> tuple[Path, list[int]]:
    if type(average) is not int or average < 1:
        raise InputError(f"--average must be a whole number >= 1, got {average!r}")
    ck = Path(checkpoint)
    if ck.is_dir():
        found = latest_checkpoint(ck)
        if found is None:
            raise InputError(f"{ck}: no ckpt-*.pt checkpoint in this folder")
        ck = found
    out = Path(output)
    if out.suffix != ".safetensors":
        raise InputError(f"{out}: release artifacts must end in .safetensors")
    refuse_overwrite([out], {"checkpoint": ck})
    state = load_checkpoint(ck)
    kind = state.get("kind")
    if kind not in EXPORTERS:
        raise ArtifactError(f"{ck}: checkpoint of unknown kind {kind!r}")
    step = int(state.get("step", 0))
    before = [p for s, p in list_checkpoints(ck.parent) if s < step][-(average - 1):] if average > 1 else []
    if len(before) < average - 1:
        raise InputError(f"{ck}: --average {average} needs {average - 1} earlier checkpoints in "
                         f"{ck.parent}, found {len(before)}")
    steps = [step]
    if before:
        from text2behaviour.core.checkpoints import average_states

        states = [load_checkpoint(p) for p in before] + [state]
        if len({(s.get("kind"), json.dumps(json.loads(s.get("meta") or "{}").get("config"), sort_keys=True))
                for s in states}) > 1:
            raise InputError(f"{ck}: --average: the checkpoints in {ck.parent} are not of one model")
        steps = [int(s.get("step", 0)) for s in states]
        state = average_states(states)
    if voice is None:
        return _resolve(EXPORTERS[kind])(state, out), steps
    if kind != "tts":
        raise InputError(f"{ck}: --voice names a TTS model's voice; this is a {kind!r} checkpoint")
    check_voice_name(voice)
    return _resolve(EXPORTERS[kind])(state, out, voice=voice), steps
