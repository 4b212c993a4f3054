"""Synthesizer: text -> speech (TTS + vocoder) -> gesture (MoGlow) with timings.

Gesture control features are computed from the *synthesised waveform*, with the same function
used on natural audio in training (docs/ARCHITECTURE.md). For a waveform of D seconds the motion has
round(D * fps) frames, so the BVH and the wav last the same time within one motion frame.
"""

from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from text2behaviour.core.artifacts import artifact_step
from text2behaviour.core.errors import ArtifactError, IncompatibleError, InputError
from text2behaviour.core.features import num_frames
from text2behaviour.core.memory import release_memory
from text2behaviour.core.model_lookup import artifact_voice, check_models_dir, find_model, find_tts
from text2behaviour.core.spectral import GriffinLimConfig, is_griffin_lim
from text2behaviour.pipeline.options import SynthesisOptions

__all__ = ["Synthesizer", "SpeechResult", "SynthesisResult", "find_model"]


@dataclass
class SpeechResult:
    wav: np.ndarray  # (samples,) float32 in [-1, 1]
    sample_rate: int
    mel: np.ndarray  # (n_mels, T) natural-log mel
    tokens: list[dict]  # {"symbol", "kind", "word", "start", "end"[, "stress"]} seconds (tts.visemes.fold_tokens)
    words: list[dict]  # {"text", "start", "end"} seconds
    finished: bool  # every chunk stopped with all tokens attended
    normalized: str = ""
    pace: float = 1.0  # the pace it was spoken at: options.pace x the text's SSML <prosody rate>

    @property
    def duration_s(self) -> float:
        return len(self.wav) / self.sample_rate

    @property
    def visemes(self) -> list[dict]:
        """[{"start", "end", "viseme"}] (Oculus set) covering the wav, from the token timings
        (tts.visemes; the table is in docs/USER_GUIDE.md)."""
        from text2behaviour.tts.visemes import visemes

        return visemes(self.tokens, self.duration_s)


@dataclass
class SynthesisResult:
    text: str
    speech: SpeechResult
    motions: np.ndarray  # (n_samples, n_frames, D) model features
    fps: float
    options: SynthesisOptions = field(default_factory=SynthesisOptions)
    info: dict[str, Any] = field(default_factory=dict)
    synthesizer: Any = field(default=None, repr=False, compare=False)  # the Synthesizer that made it

    @property
    def n_frames(self) -> int:
        return int(self.motions.shape[1])

    @property
    def seeds(self) -> list[int]:
        return self.options.seeds

    @property
    def visemes(self) -> list[dict]:
        """The speech's visemes (SpeechResult.visemes)."""
        return self.speech.visemes

    def lipsync(self, fps: float | None = None, n_frames: int | None = None) -> dict[str, Any]:
        """Per-frame ARKit mouth weights of the speech ({"format": "arkit", "fps", "n_frames",
        "names", "weights"}, tts.visemes.lipsync_record) at `fps` (default: the written motion's,
        options.fps or the model's) for `n_frames` frames (default: the motion's at that rate)."""
        from text2behaviour.tts.visemes import lipsync_record

        fps = float(fps or self.options.fps or self.fps)
        n = num_frames(self.speech.duration_s, fps) if n_frames is None else int(n_frames)
        return lipsync_record(self.visemes, max(1, n), fps)

    def save(self, folder: str | os.PathLike, name: str = "utt", video: bool | None = None,
             fps: float | None = None, video_size: int | None = None) -> dict[str, Any]:
        """Write NAME.wav, NAME.bvh (NAME_2.bvh ... for more samples), NAME.mp4 and NAME.json
        into `folder`, as `t2b synth` does. `video`, `fps` (retime the motion to any frame rate)
        and `video_size` default to this result's options. Returns the JSON record (file names
        under "files")."""
        from text2behaviour.pipeline.outputs import write_outputs

        if self.synthesizer is None:
            raise InputError("this result has no Synthesizer to write its motion with; "
                             "use pipeline.outputs.write_outputs(result, synthesizer, folder, name)")
        changes = {k: v for k, v in (("video", video), ("fps", fps), ("video_size", video_size)) if v is not None}
        res = dataclasses.replace(self, options=self.options.replace(**changes)) if changes else self
        return write_outputs(res, self.synthesizer, folder, name)

    @property
    def style(self) -> dict[str, Any]:
        return self.options.style_record(self.synthesizer.gesture_model if self.synthesizer else None)


class Synthesizer:
    """Loads TTS, vocoder and gesture models, checks they fit, and turns text into behaviour."""

    def __init__(self, tts=None, vocoder=None, gesture=None, models: str | os.PathLike | None = None,
                 device: str = "cpu") -> None:
        self.tts, self.vocoder, self.gesture_model = tts, vocoder, gesture
        self.models, self.device = models, device  # where for_voice finds another voice's TTS
        self._voices: dict[str, Synthesizer] = {}
        self.check()

    @property
    def voice(self) -> str | None:
        """The loaded TTS's voice (what `--voice NAME` names; core.model_lookup.artifact_voice)."""
        if self.tts is None:
            return None
        return artifact_voice(getattr(self.tts, "meta", {}) or {}, Path(str(getattr(self.tts, "path", "") or "tts")))

    def for_voice(self, voice: str | None) -> Synthesizer:
        """This Synthesizer speaking with `voice` (None, or the loaded TTS's own voice: itself).
        The voice's TTS is found among the installed models (core.model_lookup.find_tts: an
        unknown voice is an InputError listing the voices), loaded once and kept; the gesture
        model is shared, and so is the vocoder (Griffin-Lim: one for that TTS's MelSpec and
        Griffin-Lim options)."""
        if voice is None or voice == self.voice:
            return self
        self._need("tts")
        if voice not in self._voices:
            from text2behaviour.tts.inference import TTS
            from text2behaviour.vocoder import load_vocoder

            path = find_tts(voice, self.models)
            t = TTS.from_artifact(path, device=self.device)
            t.path = str(path)
            v = self.vocoder
            if v is not None and is_griffin_lim(v.name) and (v.melspec != t.melspec
                                                           or v.config != GriffinLimConfig(**t.griffinlim)):
                v = load_vocoder("griffinlim", device=self.device, melspec=t.melspec, **t.griffinlim)
            other = Synthesizer(t, v, self.gesture_model, self.models, self.device)
            other._voices = self._voices  # one cache for all voices
            self._voices[voice] = other
        return self._voices[voice]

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
        voice: str | None = None,
    ) -> Synthesizer:
        """Load the models in `models` (or the shipped defaults). `need` picks the stages;
        `voice` the TTS (core.model_lookup.find_tts; None: the default one; an explicit `tts`
        path wins). A `models` folder that does not exist is an InputError, never a silent
        fallback."""
        t = v = g = None
        check_models_dir(models)
        if "tts" in need:
            from text2behaviour.tts.inference import TTS

            path = tts or find_tts(voice, models)
            t = TTS.from_artifact(path, device=device)
            t.path = str(path)
        if "vocoder" in need:
            from text2behaviour.vocoder import load_vocoder

            if is_griffin_lim(vocoder):
                # Griffin-Lim inverts any MelSpec: use the TTS model's own, and the options it asks for
                v = load_vocoder("griffinlim", device=device,
                                 **({"melspec": t.melspec, **t.griffinlim} if t is not None else {}))
            else:
                spec = vocoder
                if vocoder == "hifigan" and models is not None:
                    try:
                        spec = str(find_model("vocoder", models))
                    except ArtifactError:
                        spec = "hifigan"
                elif vocoder == "vocos" and models is not None:
                    from text2behaviour.vocoder.load import default_vocos_path

                    spec = str(default_vocos_path(models))
                v = load_vocoder(spec, device=device)
        if "gesture" in need:
            from text2behaviour.gesture.inference import GestureModel

            path = gesture or find_model("gesture", models)
            g = GestureModel.from_artifact(path, device=device)
            g.path = str(path)
        return cls(t, v, g, models, device)

    def check(self) -> None:
        """Raise IncompatibleError naming what does not fit (MelSpec, sample rate, fps)."""
        if self.tts is not None and self.vocoder is not None:
            voc = f"the vocoder '{self.vocoder.name}'"
            self.tts.melspec.check_compatible(self.vocoder.melspec, "the TTS model", voc)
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
    def speak(self, text: str, options: SynthesisOptions | None = None, progress=None,
              limit_s: float | None = None, why: str = "") -> SpeechResult:
        """Text -> waveform at the TTS sample rate, plus token and word timings
        (uses options.breaths, fillers, pace, seed). progress(message), when given, hears how
        far the work is (for a terminal). Speech over `limit_s` seconds (default: the output
        limit, core.limits; `why` says where a smaller one comes from) is refused: before
        decoding as planned, and before vocoding as decoded."""
        from text2behaviour.core.limits import check_duration

        o = options or SynthesisOptions()
        self._need("tts", "vocoder")
        if o.voice is not None and o.voice != self.voice:
            return self.for_voice(o.voice).speak(text, o, progress, limit_s, why)
        if not isinstance(text, str) or not text.strip():
            raise InputError("text is empty")
        tell = progress or (lambda _m: None)
        out = self.tts.synthesize(text, breaths=o.breaths, fillers=o.fillers, pace=o.pace, seed=o.seed,
                                  progress=lambda d, n: tell(f"speech: {d}/{n} chunks"), limit_s=limit_s, why=why)
        check_duration(out.duration_s, limit_s=limit_s, why=why, what="the speech lasts")
        tell(f"vocoding {out.duration_s:.1f} s of speech ({self.vocoder.name})")
        release_memory()  # the TTS's freed buffers, before the vocoder's (core/memory.py)
        wav = np.asarray(self.vocoder.vocode_numpy(out.mel), dtype=np.float32)  # Griffin-Lim: numpy, no torch
        release_memory()
        from text2behaviour.tts.visemes import fold_tokens

        return SpeechResult(
            wav=wav,
            sample_rate=self.vocoder.sample_rate,
            mel=out.mel,
            tokens=fold_tokens(out.tokens, len(wav) / self.vocoder.sample_rate),  # stress folded, gaps paused
            words=list(out.words),
            finished=bool(out.finished),
            normalized=getattr(out, "normalized", ""),
            pace=float(getattr(out, "pace", o.pace)),
        )

    def gesture(self, wav: np.ndarray, sample_rate: int, options: SynthesisOptions | None = None) -> np.ndarray:
        """Waveform (any sample rate) -> (samples, round(D * fps), D_motion) motion features
        (uses options.style, style_units, style_curve, temperature, smoothing, seed, samples)."""
        o = options or SynthesisOptions()
        self._need("gesture")
        g = self.gesture_model
        self.check_recording(len(wav) / sample_rate, o)
        expected = num_frames(len(wav) / sample_rate, g.fps)
        curve = None
        if o.style_curve is not None:
            from text2behaviour.pipeline.style import read_style_curve

            curve = read_style_curve(o.style_curve, expected, g.fps)
        motions = g.sample(
            wav, sample_rate, style=o.style or None, style_units=o.style_units, style_curve=curve,
            temperature=o.temperature, smoothing=o.smoothing, seed=o.seed, n_samples=o.samples,
            timing=o.speech_timing,
        )
        if motions.shape[1] != expected:  # the contract every output relies on
            raise IncompatibleError(f"gesture model returned {motions.shape[1]} frames, expected {expected}")
        return motions

    def check_recording(self, duration_s: float, options: SynthesisOptions | None = None, where: str = "") -> None:
        """InputError naming the limit when gesture for `duration_s` seconds of audio with these
        options (samples, fps) would pass the output limits (pipeline.options.output_limit), or
        when it is shorter than one motion frame (a 1-sample or cut-short file)."""
        from text2behaviour.core.limits import check_duration
        from text2behaviour.pipeline.options import output_limit

        self._need("gesture")
        fps = self.gesture_model.fps
        if num_frames(duration_s, fps) < 1:  # not one motion frame: an empty BVH is no answer
            raise InputError(f"{where or 'the recording'}: {duration_s:.3g} s of audio is too short for gesture; "
                             f"at least {0.5 / fps:.3g} s (one motion frame at {fps:g} fps)")
        limit, why = output_limit(options or SynthesisOptions(), fps)
        check_duration(duration_s, limit_s=limit, why=why, what=f"{where}: the recording lasts" if where else
                       "the recording lasts")

    def resolve(self, options: SynthesisOptions | None = None) -> SynthesisOptions:
        """The options as the gesture model uses them: physical style values clamped to its
        training range (the requests kept in `clamped_from`); InputError for unknown styles
        and quantiles outside 0..1."""
        o = options or SynthesisOptions()
        self._need("gesture")
        used, clamped = self.gesture_model.clamp_style(o.style, o.style_units)
        return o.replace(style=used, clamped_from={**o.clamped_from, **clamped}) if clamped else o

    def synthesize(self, text: str, options: SynthesisOptions | None = None, progress=None) -> SynthesisResult:
        """Text -> speech + options.samples gesture samples driven by that speech (progress: see speak).

        The options were validated by SynthesisOptions (the style curve file's format too); the
        style names and every style and curve value are checked against the gesture model here,
        before the TTS runs."""
        self._need("tts", "vocoder", "gesture")
        if options is not None and options.voice is not None and options.voice != self.voice:
            return self.for_voice(options.voice).synthesize(text, options, progress)
        o = self.resolve(options)
        self.gesture_model.check_style(o.style, o.style_units)
        if o.style_curve is not None:  # every written value: interpolation stays between them
            from text2behaviour.pipeline.style import style_curve_points

            self.gesture_model.check_style(style_curve_points(o.style_curve)[1], o.style_units, curve=True)
        from text2behaviour.pipeline.options import output_limit

        speech = self.speak(text, o, progress, *output_limit(o, self.gesture_model.fps))
        fps = self.gesture_model.fps
        if num_frames(speech.duration_s, fps) < 1:  # a few ms of speech: pad to one motion frame, never an empty BVH
            short = int(np.ceil(speech.sample_rate / fps)) - len(speech.wav)
            speech.wav = np.concatenate([speech.wav, np.zeros(short, dtype=speech.wav.dtype)])
        if progress is not None:
            progress(f"gesture: {o.samples} sample(s) of {num_frames(speech.duration_s, fps)} frames")
        motions = self.gesture(speech.wav, speech.sample_rate, o)
        release_memory()
        return SynthesisResult(
            text=text,
            speech=speech,
            motions=motions,
            fps=fps,
            options=o,
            info=self.describe(),
            synthesizer=self,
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
                    "train_step": artifact_step(meta),
                }
                if key == "tts":  # which acoustic model (tts/archs.py): "attention" or "durations"; its voice
                    d[key]["arch"] = m.arch.name
                    d[key]["voice"] = self.voice
        if self.vocoder is not None:
            d["vocoder"] = {"name": self.vocoder.name}
        return d
