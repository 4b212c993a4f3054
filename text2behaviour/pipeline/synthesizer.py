"""Synthesizer: text -> speech (TTS + vocoder) -> gesture (MoGlow) with timings.

Gesture control features are computed from the *synthesised waveform*, with the same function
used on natural audio in training (DESIGN.md). For a waveform of D seconds the motion has
round(D * fps) frames, so the BVH and the wav last the same time within one motion frame.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from text2behaviour.core.errors import ArtifactError, IncompatibleError, InputError
from text2behaviour.core.features import num_frames
from text2behaviour.pipeline.options import check_values
from text2behaviour.pipeline.registry import check_models_dir, model_dirs

__all__ = ["Synthesizer", "SpeechResult", "SynthesisResult", "find_model"]


@dataclass
class SpeechResult:
    wav: np.ndarray  # (samples,) float32 in [-1, 1]
    sample_rate: int
    mel: np.ndarray  # (n_mels, T) natural-log mel
    tokens: list[dict]  # {"symbol", "kind", "word", "start", "end"} seconds
    words: list[dict]  # {"text", "start", "end"} seconds
    finished: bool  # every chunk stopped with all tokens attended
    normalized: str = ""

    @property
    def duration_s(self) -> float:
        return len(self.wav) / self.sample_rate


@dataclass
class SynthesisResult:
    text: str
    speech: SpeechResult
    motions: np.ndarray  # (n_samples, n_frames, D) model features
    fps: float
    style: dict[str, Any]
    seeds: list[int]
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def n_frames(self) -> int:
        return int(self.motions.shape[1])


def find_model(kind: str, models: str | os.PathLike | None = None) -> Path:
    """Newest-named `<kind>*.safetensors` in the first model folder that has one.

    A `models` folder that does not exist is an InputError (never silently the defaults)."""
    check_models_dir(models)
    for d in model_dirs(models):
        if d.is_dir():
            found = sorted(d.glob(f"{kind}*.safetensors"))
            if found:
                return found[-1]
    where = ", ".join(str(d) for d in model_dirs(models))
    raise ArtifactError(f"no {kind} model installed (searched {where}); pass --models DIR")


class Synthesizer:
    """Loads TTS, vocoder and gesture models, checks they fit, and turns text into behaviour."""

    def __init__(self, tts=None, vocoder=None, gesture=None) -> None:
        self.tts, self.vocoder, self.gesture_model = tts, vocoder, gesture
        self.check()

    # ------------------------------------------------------------------ loading
    @classmethod
    def load(
        cls,
        models: str | os.PathLike | None = None,
        vocoder: str = "griffinlim",
        tts: str | os.PathLike | None = None,
        gesture: str | os.PathLike | None = None,
        device: str = "cpu",
        need: tuple[str, ...] = ("tts", "vocoder", "gesture"),
    ) -> Synthesizer:
        """Load the models in `models` (or the shipped defaults). `need` picks the stages."""
        t = v = g = None
        check_models_dir(models)
        if "tts" in need:
            from text2behaviour.tts.inference import TTS

            path = tts or find_model("tts", models)
            t = TTS.from_artifact(path, device=device)
            t.path = str(path)
        if "vocoder" in need:
            from text2behaviour.vocoder import load_vocoder

            if vocoder in ("griffinlim", "griffin-lim", "gl"):
                # Griffin-Lim inverts any MelSpec: use the TTS model's own.
                v = load_vocoder("griffinlim", device=device, **({"melspec": t.melspec} if t is not None else {}))
            else:
                spec = vocoder
                if vocoder == "hifigan" and models is not None:
                    try:
                        spec = str(find_model("vocoder", models))
                    except ArtifactError:
                        spec = "hifigan"
                v = load_vocoder(spec, device=device)
        if "gesture" in need:
            from text2behaviour.gesture.inference import GestureModel

            path = gesture or find_model("gesture", models)
            g = GestureModel.from_artifact(path, device=device)
            g.path = str(path)
        return cls(t, v, g)

    def check(self) -> None:
        """Raise IncompatibleError naming what does not fit (MelSpec, sample rate, fps)."""
        if self.tts is not None and self.vocoder is not None:
            self.tts.melspec.check_compatible(self.vocoder.melspec, "the TTS model", f"the vocoder '{self.vocoder.name}'")
            if self.vocoder.sample_rate != self.tts.melspec.sample_rate:
                raise IncompatibleError(
                    f"vocoder sample rate {self.vocoder.sample_rate} != TTS sample rate {self.tts.melspec.sample_rate}"
                )
        if self.gesture_model is not None and not (self.gesture_model.fps > 0):
            raise IncompatibleError(f"gesture model has an invalid frame rate {self.gesture_model.fps}")

    def _need(self, *stages: str) -> None:
        have = {"tts": self.tts, "vocoder": self.vocoder, "gesture": self.gesture_model}
        missing = [s for s in stages if have[s] is None]
        if missing:
            raise ArtifactError(f"this Synthesizer was loaded without a {' or '.join(missing)} model")

    # ------------------------------------------------------------------ stages
    def speak(self, text: str, breaths: str = "marked", fillers: str = "marked", pace: float = 1.0, seed: int = 0) -> SpeechResult:
        """Text -> waveform at the TTS sample rate, plus token and word timings."""
        import torch

        self._need("tts", "vocoder")
        check_values(seed=seed, pace=pace)
        if not isinstance(text, str) or not text.strip():
            raise InputError("text is empty")
        out = self.tts.synthesize(text, breaths=breaths, fillers=fillers, pace=pace, seed=seed)
        with torch.no_grad():
            wav = self.vocoder(torch.from_numpy(np.ascontiguousarray(out.mel))[None])[0].cpu().numpy()
        wav = np.asarray(wav, dtype=np.float32)
        return SpeechResult(
            wav=wav,
            sample_rate=self.vocoder.sample_rate,
            mel=out.mel,
            tokens=list(out.tokens),
            words=list(out.words),
            finished=bool(out.finished),
            normalized=getattr(out, "normalized", ""),
        )

    def gesture(
        self,
        wav: np.ndarray,
        sample_rate: int,
        style: dict[str, float] | None = None,
        style_units: str = "quantile",
        style_curve: dict[str, np.ndarray] | None = None,
        temperature: float = 1.0,
        seed: int = 0,
        n_samples: int = 1,
    ) -> np.ndarray:
        """Waveform (any sample rate) -> (n_samples, round(D * fps), D_motion) motion features."""
        self._need("gesture")
        check_values(seed, n_samples, temperature)
        g = self.gesture_model
        motions = g.sample(
            wav, sample_rate, style=style or None, style_units=style_units, style_curve=style_curve,
            temperature=temperature, seed=seed, n_samples=n_samples,
        )
        expected = num_frames(len(wav) / sample_rate, g.fps)
        if motions.shape[1] != expected:  # the contract every output relies on
            raise IncompatibleError(f"gesture model returned {motions.shape[1]} frames, expected {expected}")
        return motions

    def synthesize(
        self,
        text: str,
        breaths: str = "marked",
        fillers: str = "marked",
        pace: float = 1.0,
        style: dict[str, float] | None = None,
        style_units: str = "quantile",
        style_curve_path: str | os.PathLike | None = None,
        temperature: float = 1.0,
        seed: int = 0,
        n_samples: int = 1,
    ) -> SynthesisResult:
        """Text -> speech + N gesture samples driven by that speech.

        Every option (seed, samples, temperature, pace, style names and values, the style curve
        file) is checked before the TTS runs, so a bad one fails in milliseconds."""
        self._need("tts", "vocoder", "gesture")
        check_values(seed, n_samples, temperature, pace)
        self.gesture_model.check_style(style, style_units)
        if style_curve_path is not None:
            from text2behaviour.pipeline.style import read_style_curve

            self.gesture_model.check_style(read_style_curve(style_curve_path, 1, self.gesture_model.fps), style_units,
                                           curve=True)
        speech = self.speak(text, breaths=breaths, fillers=fillers, pace=pace, seed=seed)
        fps = self.gesture_model.fps
        if num_frames(speech.duration_s, fps) < 1:  # a few ms of speech: pad to one motion frame, never an empty BVH
            short = int(np.ceil(speech.sample_rate / fps)) - len(speech.wav)
            speech.wav = np.concatenate([speech.wav, np.zeros(short, dtype=speech.wav.dtype)])
        curve = None
        if style_curve_path is not None:
            from text2behaviour.pipeline.style import read_style_curve

            n = num_frames(speech.duration_s, self.gesture_model.fps)
            curve = read_style_curve(style_curve_path, n, self.gesture_model.fps)
        motions = self.gesture(
            speech.wav, speech.sample_rate, style=style, style_units=style_units, style_curve=curve,
            temperature=temperature, seed=seed, n_samples=n_samples,
        )
        return SynthesisResult(
            text=text,
            speech=speech,
            motions=motions,
            fps=self.gesture_model.fps,
            style={"values": style or {}, "units": style_units, "curve": str(style_curve_path) if style_curve_path else None},
            seeds=[seed + i for i in range(n_samples)],
            info=self.describe(),
        )

    def describe(self) -> dict[str, Any]:
        """Model ids and versions for the output JSON."""
        d: dict[str, Any] = {}
        for key, m in (("tts", self.tts), ("gesture", self.gesture_model)):
            if m is not None:
                meta = getattr(m, "meta", {}) or {}
                d[key] = {
                    "name": meta.get("name"),
                    "path": str(getattr(m, "path", "") or meta.get("path", "")),
                    "package_version": meta.get("package_version"),
                    "format_version": meta.get("format_version"),
                    "train_step": meta.get("train_step", meta.get("step")),
                }
                if key == "tts":  # which acoustic model: "attention" (Tacotron 2) or "durations"
                    d[key]["arch"] = (meta.get("config") or {}).get("arch", "attention")
        if self.vocoder is not None:
            d["vocoder"] = {"name": self.vocoder.name}
        return d
