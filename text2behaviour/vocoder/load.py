"""Build a Vocoder from a spec string: "griffinlim", "hifigan" (the installed default), "vocos" (the
installed Vocos-style one) or a path."""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING, Any

from text2behaviour.core.artifacts import build_model, load_artifact, read_artifact_metadata
from text2behaviour.core.errors import ArtifactError, InputError
from text2behaviour.core.features import MelSpec
from text2behaviour.core.io import refuse_overwrite
from text2behaviour.core.model_lookup import find_model, model_dirs
from text2behaviour.core.spectral import is_griffin_lim
from text2behaviour.vocoder.base import Vocoder

if TYPE_CHECKING:  # the neural generators (and torch) are imported when one is loaded
    import torch

    from text2behaviour.vocoder.hifigan import HiFiGANGenerator
    from text2behaviour.vocoder.vocos import VocosGenerator

__all__ = ["HiFiGANVocoder", "load_vocoder", "default_hifigan_path", "default_vocos_path", "MAX_VOCODE_S"]

MAX_VOCODE_S = 3600  # one hour: input, mel and output of a call stay well under 1 GB


class HiFiGANVocoder(Vocoder):
    """A trained neural generator, HiFi-GAN (weight norm already folded) or Vocos, with its MelSpec."""

    def __init__(self, generator: HiFiGANGenerator | VocosGenerator, melspec: MelSpec, name: str = "hifigan",
                 device: str = "cpu", meta: dict[str, Any] | None = None) -> None:
        if generator.config.hop_length != melspec.hop_length or generator.config.n_mels != melspec.n_mels:
            raise ArtifactError(
                f"vocoder {name}: generator (hop {generator.config.hop_length}, {generator.config.n_mels} "
                f"mels) does not match its MelSpec (hop {melspec.hop_length}, {melspec.n_mels} mels)"
            )
        super().__init__(melspec, name, device)
        self.generator = generator.eval().to(device)
        self.meta = meta or {}

    def to(self, device: str) -> HiFiGANVocoder:
        self.generator.to(device)
        return super().to(device)

    def describe(self) -> dict:
        d = super().describe()
        d.update(parameters=sum(p.numel() for p in self.generator.parameters()),
                 quick=bool(self.meta.get("quick", False)), path=self.meta.get("path"))
        return d

    def _generate(self, mel: torch.Tensor) -> torch.Tensor:
        return self.generator(mel).squeeze(1)

    @classmethod
    def from_artifact(cls, path: str | os.PathLike, device: str = "cpu") -> HiFiGANVocoder:
        from text2behaviour.vocoder.hifigan import HiFiGANConfig, HiFiGANGenerator
        from text2behaviour.vocoder.vocos import VocosConfig, VocosGenerator

        art = load_artifact(path, kind="vocoder")
        art.require("melspec", types={"melspec": dict})
        arch = art.meta.get("architecture", "hifigan")
        if arch not in ("hifigan", "vocos"):
            raise ArtifactError(f"{path}: unknown vocoder architecture {arch!r}")
        try:
            gcfg = (VocosConfig if arch == "vocos" else HiFiGANConfig).from_dict(art.config)
            spec = MelSpec.from_dict(art.meta["melspec"])
        except (TypeError, ValueError, InputError) as e:
            raise ArtifactError(f"{path}: bad vocoder config or melspec in metadata ({e})") from e
        g = build_model(art, lambda: VocosGenerator(gcfg) if arch == "vocos"
                        else HiFiGANGenerator(gcfg, weight_norm=False), "vocoder")
        meta = {**art.meta, "path": str(path)}
        return cls(g, spec, name=str(art.meta.get("name", Path(path).stem)), device=device, meta=meta)


def default_hifigan_path() -> Path:
    """The installed HiFi-GAN: core.model_lookup.find_model("vocoder") ($T2B_MODELS, then the
    shipped assets; the last-named vocoder*.safetensors)."""
    try:
        return find_model("vocoder")
    except ArtifactError:
        where = " or ".join(str(d) for d in model_dirs())
        raise ArtifactError(
            f"no HiFi-GAN vocoder is installed (no vocoder*.safetensors in {where}); use --vocoder "
            "griffinlim, pass an artifact path, or train one with `t2b train vocoder`"
        ) from None


def default_vocos_path(extra: str | os.PathLike | None = None) -> Path:
    """The installed Vocos-style vocoder: core.model_lookup.find_model("vocoder", extra) among the
    artifacts whose architecture is "vocos" (a missing --models folder: find_model's InputError)."""
    try:
        return find_model("vocoder", extra, accept=lambda p: _architecture(p) == "vocos")
    except ArtifactError:
        raise ArtifactError(
            f"no Vocos vocoder is installed (no vocoder*.safetensors of architecture vocos in "
            f"{' or '.join(str(d) for d in model_dirs(extra))}); use --vocoder griffinlim, pass an artifact "
            "path, or train one with `bash recipes/demo/build.sh train-vocoder`"
        ) from None


def _architecture(path: Path) -> str | None:
    try:
        return read_artifact_metadata(path, "vocoder").get("architecture", "hifigan")
    except ArtifactError:
        return None


def load_vocoder(spec: str = "griffinlim", device: str = "cpu", **opts: Any) -> Vocoder:
    """"griffinlim" | "hifigan" | "vocos" | path to a vocoder artifact -> Vocoder.

    "hifigan" is the installed neural vocoder (whatever its architecture, as before "vocos"
    existed); "vocos" the installed one of architecture vocos (default_vocos_path).

    Griffin-Lim options: melspec (MelSpec, default MelSpec()), n_iter, momentum, inversion,
    nnls_iters, init, seed, block, floor_db (core.spectral.GriffinLimConfig). HiFi-GAN takes
    no options (its MelSpec comes from the artifact).
    """
    key = str(spec)
    if is_griffin_lim(key):
        from text2behaviour.vocoder.griffinlim import GriffinLimConfig, GriffinLimVocoder

        melspec = opts.pop("melspec", None)
        try:
            cfg = GriffinLimConfig(**opts)
        except TypeError as e:
            raise InputError(f"griffinlim: unknown option ({e})") from e
        return GriffinLimVocoder(melspec, cfg, device=device)
    if opts:
        raise InputError(f"vocoder {key}: unexpected option(s) {', '.join(sorted(opts))} (Griffin-Lim only)")
    if key.lower() == "hifigan":
        return HiFiGANVocoder.from_artifact(default_hifigan_path(), device=device)
    if key.lower() == "vocos":
        return HiFiGANVocoder.from_artifact(default_vocos_path(), device=device)
    p = Path(key)
    if not p.exists():
        raise ArtifactError(f"{p}: vocoder not found (expected griffinlim, hifigan, vocos or an artifact path)")
    return HiFiGANVocoder.from_artifact(p, device=device)


def vocode_file(
    wav_in: str | os.PathLike,
    wav_out: str | os.PathLike,
    vocoder: str = "griffinlim",
    n_iter: int | None = None,
    device: str = "cpu",
) -> dict[str, Any]:
    """Copy synthesis of one recording (any sample rate): analyse to the vocoder's MelSpec,
    resynthesise, write wav_out at the vocoder's rate. Returns a summary dict."""
    import time

    from text2behaviour.core.audio import audio_info, read_audio, write_wav
    from text2behaviour.vocoder.base import copy_synthesis

    opts = {} if n_iter is None else {"n_iter": n_iter}
    if opts and not is_griffin_lim(vocoder):
        raise InputError("--iters applies only to --vocoder griffinlim")
    src, dst = Path(wav_in), Path(wav_out)
    if dst.suffix.lower() != ".wav":
        raise InputError(f"{dst}: output must end in .wav")
    refuse_overwrite([dst], {"recording": src})  # however spelled: nosuchdir/../in.wav, links
    voc = load_vocoder(vocoder, device=device, **opts)
    info = audio_info(src)
    if info["duration_s"] > MAX_VOCODE_S:
        raise InputError(f"{src}: {info['duration_s']:.0f} s of audio is more than the {MAX_VOCODE_S} s "
                         "that one vocode call takes; cut it into parts")
    wav, sr = read_audio(wav_in)
    t0 = time.perf_counter()
    out = copy_synthesis(voc, wav, sr)
    elapsed = time.perf_counter() - t0
    write_wav(wav_out, out, voc.sample_rate)
    dur = len(out) / voc.sample_rate
    return {"vocoder": voc.name, "input_rate": sr, "sample_rate": voc.sample_rate, "seconds": dur,
            "rtf": elapsed / dur if dur else 0.0, "output": str(wav_out)}
