"""Streaming synthesis: audio and motion chunk by chunk, with style changes mid-stream.

    st = BehaviourStream(synth, "Hello there. [breath] How are you?", SynthesisOptions(style={"height": 0.7}))
    for ev in st:                   # "start", then "audio" / "motion" in order, then "done"
        ...
        st.set_style({"height": 0.2})   # from any thread: applies to the next motion frames

The TTS decodes one chunk (sentence, breath group or pause) at a time. Its mel goes to a
BlockVocoder that vocodes it in blocks (the first one short, so the first audio comes early)
and crossfades the blocks over a few frames; the audio goes to a MotionStream (gesture/stream.py)
that samples every frame as soon as the audio under its one-second look-ahead exists. Audio
pieces and motion blocks are gap-free: piece k starts at the sample where piece k - 1 ended,
motion block k at the frame where block k - 1 ended; the motion has round(D * fps) frames.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator
from typing import Any

import numpy as np

from text2behaviour.core.errors import InputError, T2BError
from text2behaviour.core.features import num_frames
from text2behaviour.pipeline.options import SynthesisOptions
from text2behaviour.pipeline.synthesizer import SpeechResult, SynthesisResult

__all__ = ["BlockVocoder", "BehaviourStream", "StreamCancelled", "StreamResult"]


class StreamResult(SynthesisResult):
    """A streamed SynthesisResult: its JSON `style` also lists the changes made mid-stream."""

    changes: list[dict[str, Any]]

    @property
    def style(self) -> dict[str, Any]:
        return {**self.options.style_record(), "changes": list(getattr(self, "changes", []))}


class StreamCancelled(T2BError):
    """The stream was cancelled or ran past its deadline."""

    exit_code = 1


class BlockVocoder:
    """Vocode a mel that grows chunk by chunk, in blocks cut at quiet frames.

    Block k covers mel frames [cut_k, cut_k+1) plus `ctx` frames of context on each side; the
    2 * ctx frames around a cut are a linear crossfade of the two blocks. The first cut lies in
    [first_frames, first_frames + slack], later ones `block_frames` apart (+ slack), each at the
    frame of least energy in that range. Without a cut the output equals vocoding the whole mel.
    """

    CTX = 8  # frames of context each side of a cut (93 ms at 22 050 Hz, hop 256)

    def __init__(self, vocoder, first_frames: int = 110, block_frames: int = 344, ctx: int = CTX,
                 slack: int = 24) -> None:
        self.v, self.hop = vocoder, vocoder.melspec.hop_length
        self.first, self.block, self.ctx, self.slack = first_frames, block_frames, ctx, slack
        self._mel: list[np.ndarray] = []
        self._n = 0
        self._a = 0  # first frame not yet vocoded
        self._tail: np.ndarray | None = None  # previous block's last 2 * ctx frames of audio

    def add(self, mel: np.ndarray) -> None:
        """Append (n_mels, k) natural-log mel frames."""
        self._mel.append(np.asarray(mel, np.float32))
        self._n += mel.shape[1]

    def _vocode(self, lo: int, hi: int) -> np.ndarray:
        import torch

        mel = np.concatenate(self._mel, axis=1) if len(self._mel) > 1 else self._mel[0]
        self._mel = [mel]
        with torch.no_grad():
            wav = self.v(torch.from_numpy(np.ascontiguousarray(mel[:, lo:hi]))[None])[0]
        return np.asarray(wav.cpu().numpy(), np.float32)

    def pop(self, final: bool = False) -> list[np.ndarray]:
        """Audio pieces now complete, in order (after final=True: everything)."""
        out: list[np.ndarray] = []
        c, x = self.ctx, 2 * self.ctx * self.hop
        while self._a < self._n:
            target = (self.first if self._a == 0 else self._a + self.block)
            if self._n >= target + self.slack + c:
                mel = np.concatenate(self._mel, axis=1)
                self._mel = [mel]
                energy = mel[:, target : target + self.slack + 1].mean(0)
                b, last = target + int(np.argmin(energy)), False
            elif final:
                b, last = self._n, True
            else:
                break
            lo = self._a - c if self._tail is not None else self._a
            wav = self._vocode(lo, b if last else b + c)
            if self._tail is not None:
                w = np.linspace(0.0, 1.0, x, endpoint=False, dtype=np.float32)
                out.append(self._tail * (1 - w) + wav[:x] * w)
                wav = wav[x:]
            if last:
                out.append(wav)
                self._tail = None
            else:
                out.append(wav[:-x])
                self._tail = wav[-x:]
            self._a = b
        return [p for p in out if len(p)]


class BehaviourStream:
    """Iterate for events; see the module docstring. One stream, one motion sample.

    lead_s: when set, motion is made at most this far ahead of the listener's clock (started at
    the first audio piece), so a style change reaches the figure within lead_s of playback;
    None makes everything as fast as possible (tests, benchmarks, files).
    deadline_s: wall-clock budget; past it the stream raises StreamCancelled.
    """

    def __init__(self, synth, text: str, options: SynthesisOptions | None = None, *,
                 motion_block: int = 10, lead_s: float | None = None,
                 deadline_s: float | None = None) -> None:
        from text2behaviour.gesture.stream import MotionStream

        o = options or SynthesisOptions()
        synth._need("tts", "vocoder", "gesture")
        if not text or not text.strip():
            raise InputError("text is empty")
        if o.samples != 1 or o.style_curve is not None:
            raise InputError("a stream makes one gesture sample, styled by values (not a style curve)")
        self.synth, self.text, self.options = synth, text, o
        self.g = synth.gesture_model
        self.sr = synth.vocoder.sample_rate
        self.opts = {"breaths": o.breaths, "fillers": o.fillers, "pace": o.pace, "seed": o.seed}
        self.changes: list[dict[str, Any]] = []
        self.units = o.style_units
        self.motion = MotionStream(self.g, self.sr, temperature=o.temperature, seed=o.seed,
                                   style=o.style or None, style_units=o.style_units)
        # the first block ends just past the audio that the first motion frame's look-ahead needs
        first = int(np.ceil(self.motion.reach_s(0) * synth.tts.melspec.fps)) + BlockVocoder.CTX
        self.vocoder = BlockVocoder(synth.vocoder, first_frames=first, slack=16)
        self.motion_block, self.lead_s = max(1, int(motion_block)), lead_s
        self._deadline = None if deadline_s is None else time.monotonic() + deadline_s
        self._pending: tuple[dict, str] | None = None
        self._lock = threading.Lock()
        self._cancelled = False
        self._clock: float | None = None
        self.result: SynthesisResult | None = None

    # ------------------------------------------------------------------ control (any thread)
    def set_style(self, style: dict[str, float] | None, style_units: str | None = None) -> None:
        """Validate now (InputError naming the control), apply from the next motion block on."""
        units = style_units or self.units
        self.motion._style_row(style, units)  # raises on unknown names or values out of range
        with self._lock:
            self._pending = (dict(style or {}), units)

    def cancel(self) -> None:
        self._cancelled = True

    def _check(self) -> None:
        if self._cancelled:
            raise StreamCancelled("stream cancelled")
        if self._deadline is not None and time.monotonic() > self._deadline:
            raise StreamCancelled("stream ran past its time limit")

    # ------------------------------------------------------------------ events
    def header(self) -> dict[str, Any]:
        from text2behaviour.gesture.bvh import format_bvh

        empty = self.g.to_bvh(np.zeros((0, self.g.representation.dim), np.float32))
        return {"type": "start", "sample_rate": self.sr, "fps": self.g.fps,
                "bvh_header": format_bvh(empty), "channels": empty.skeleton.n_channels,
                "style_names": list(self.g.style_names)}

    def __iter__(self) -> Iterator[dict[str, Any]]:
        yield self.header()
        tts = self.synth.tts
        wavs, feats, mels, tokens, words = [], [], [], [], []
        state = {"samples": 0, "frames": 0, "mel": 0, "finished": True, "normalized": ""}
        for out in tts.stream(self.text, **self.opts):
            self._check()
            t0 = state["mel"] / tts.melspec.fps
            tokens += [{**t, "start": t["start"] + t0, "end": t["end"] + t0} for t in out.tokens]
            words += [{**w, "start": w["start"] + t0, "end": w["end"] + t0} for w in out.words]
            state["finished"] &= out.finished
            state["normalized"] = out.normalized
            state["mel"] += out.mel.shape[1]
            mels.append(out.mel)
            self.vocoder.add(out.mel)
            yield from self._audio(self.vocoder.pop(), wavs, feats, state, final=False)
        yield from self._audio(self.vocoder.pop(final=True), wavs, feats, state, final=True)
        wav = np.concatenate(wavs) if wavs else np.zeros(0, np.float32)
        speech = SpeechResult(wav=wav, sample_rate=self.sr, mel=np.concatenate(mels, axis=1), tokens=tokens,
                              words=words, finished=bool(state["finished"]), normalized=state["normalized"])
        motions = np.concatenate(feats)[None]
        self.result = StreamResult(text=self.text, speech=speech, motions=motions, fps=self.g.fps,
                                   options=self.options, info=self.synth.describe())
        self.result.changes = self.changes
        yield {"type": "done", "duration_s": speech.duration_s, "frames": int(motions.shape[1]),
               "tokens": tokens, "words": words, "result": self.result}

    def _audio(self, pieces, wavs, feats, state, final: bool):
        if final and num_frames((state["samples"] + sum(map(len, pieces))) / self.sr, self.g.fps) < 1:
            pieces = [*pieces, np.zeros(int(np.ceil(self.sr / self.g.fps)), np.float32)]  # never an empty BVH
        for p in pieces:
            self._check()
            if self._clock is None:
                self._clock = time.monotonic()
            yield {"type": "audio", "start_sample": state["samples"], "samples": p}
            state["samples"] += len(p)
            wavs.append(p)
            self.motion.add_audio(p)
            yield from self._motion(feats, state, final=False)
        if final:
            yield from self._motion(feats, state, final=True)

    def _motion(self, feats, state, final: bool):
        while not self.motion.finished:
            self._check()
            with self._lock:
                pending, self._pending = self._pending, None
            if pending is not None:
                self.motion.set_style(*pending)
                self.changes.append({"frame": self.motion.frame, "values": pending[0], "units": pending[1]})
            if self.lead_s is not None and self._clock is not None:
                ahead = self.motion.frame / self.g.fps - (time.monotonic() - self._clock)
                if ahead > self.lead_s:
                    time.sleep(min(ahead - self.lead_s, 0.5))
                    continue
            n = self.motion_block if self.motion.frame else 2  # a small first block: early motion
            block = self.motion.generate(final=final, max_frames=n)
            if not len(block):
                return
            feats.append(block)
            rows = self._rows(feats, len(block))
            yield {"type": "motion", "start_frame": state["frames"], "frames": rows}
            state["frames"] += len(block)

    def _rows(self, feats, k: int) -> np.ndarray:
        """(k, n_channels) BVH motion rows of the newest k frames."""
        if self.g.representation.velocity:  # the root integrates velocities: decode from the start
            return self.g.to_bvh(np.concatenate(feats)).motion[-k:]
        return self.g.to_bvh(feats[-1]).motion
