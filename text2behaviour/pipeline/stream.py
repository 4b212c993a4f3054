"""Streaming synthesis: audio and motion chunk by chunk, with style changes mid-stream.

    st = BehaviourStream(synth, "Hello there. [breath] How are you?", SynthesisOptions(style={"height": 0.7}))
    for ev in st:                   # "start", then "audio" / "motion" in order, then "done"
        ...
        st.set_style({"height": 0.2})   # from any thread: applies to the next motion frames

The TTS decodes one chunk (sentence, breath group or pause) at a time. Its mel goes to a
BlockVocoder that vocodes it in blocks with context (the first one just long enough for the
first motion block, so both come early), which equal vocoding the whole mel at once: no seams.
The audio goes to a MotionStream (gesture/stream.py) that samples every frame as soon as the
audio under its one-second look-ahead exists, and its frames through a StreamSmoother
(gesture/smoothing.py: GestureModel.sample's default smoothing, which holds back 4 frames).
So with a constant style the streamed motion equals GestureModel.sample on the streamed audio
with its defaults. Audio pieces and motion blocks are gap-free: piece k starts at the sample
where piece k - 1 ended, motion block k at the frame where block k - 1 ended; the motion has
round(D * fps) frames.

Each decoded chunk's tokens are folded as the Synthesizer's are (tts.visemes.fold_tokens) and
its visemes go out in a "visemes" event as soon as the chunk is decoded, before its audio, so a
client can move a mouth in step; the "done" event carries the whole utterance's tokens and
visemes (SpeechResult.visemes), which may differ from the chunks' at their joins.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from text2behaviour.core.errors import InputError, T2BError
from text2behaviour.core.features import num_frames
from text2behaviour.gesture.defaults import DEFAULT_SMOOTHING
from text2behaviour.pipeline.options import SynthesisOptions
from text2behaviour.pipeline.schema import SCHEMA_VERSION
from text2behaviour.pipeline.synthesizer import SpeechResult, SynthesisResult
from text2behaviour.tts.visemes import fold_tokens, visemes

__all__ = ["BlockVocoder", "BehaviourStream", "StreamCancelled", "StreamResult", "rest_pose_bvh"]


def rest_pose_bvh(gesture_model) -> str:
    """A one-frame BVH of the gesture model's mean pose (its pose statistics' mean): the figure
    at rest that the viewer shows before any synthesis."""
    from text2behaviour.gesture.bvh import format_bvh

    g = gesture_model
    mean = g.pose_stats.denormalize(np.zeros((1, g.pose_stats.dim), np.float32))  # the mean of every channel
    return format_bvh(g.to_bvh(np.asarray(mean, np.float32)))


@dataclass
class StreamResult(SynthesisResult):
    """A streamed SynthesisResult: its JSON `style` also lists the changes made mid-stream (a
    field, so that dataclasses.replace, as in save(video=False), keeps them)."""

    changes: list[dict[str, Any]] = field(default_factory=list)

    @property
    def style(self) -> dict[str, Any]:
        return {**super().style, "changes": list(self.changes)}


class StreamCancelled(T2BError):
    """The stream was cancelled or ran past its deadline."""

    exit_code = 1


class BlockVocoder:
    """Vocode a mel that grows chunk by chunk, in blocks with context on both sides.

    Block k covers mel frames [cut_k, cut_k+1): it is vocoded with `ctx` frames of context each
    side, and consecutive blocks are crossfaded over the 2 * fade frames around their cut. The
    first cut is at `first_frames`, later blocks double in size up to `block_frames`. A vocoder
    with `generate_at_numpy` (Griffin-Lim) starts every block from the same phase per frame, so
    with enough context a block equals vocoding the whole mel at once (generate_at_numpy(mel, 0))
    to float noise: on a shipped-TTS mel at 32 iterations the worst difference near a cut is
    1.9e-6 with 32 frames (2.6e-5 with 28, 8.5e-4 with 24, 0.11 with 16; benchmarks/stream_seams.py).
    The pieces are gap-free and without seams; a position-independent (neural) vocoder is called
    per block.
    """

    CTX = 32  # frames of context each side of a cut (0.37 s at 22 050 Hz, hop 256) unless the
    # vocoder says how many it needs (GriffinLimVocoder.stream_context: 32 at its 32 iterations)
    FADE = 2  # crossfade: this many frames each side of a cut

    def __init__(self, vocoder, first_frames: int = 110, block_frames: int = 512, ctx: int | None = None,
                 fade: int = FADE) -> None:
        ctx = int(getattr(vocoder, "stream_context", self.CTX)) if ctx is None else ctx
        if not 0 <= fade <= ctx or first_frames <= 2 * fade:
            raise InputError(f"BlockVocoder: need 0 <= fade <= ctx and first_frames > 2 * fade "
                             f"(got fade {fade}, ctx {ctx}, first_frames {first_frames})")
        self.v, self.hop = vocoder, vocoder.melspec.hop_length
        self.first, self.block, self.ctx, self.fade = first_frames, max(block_frames, first_frames), ctx, fade
        self._mel: list[np.ndarray] = []  # the mel from frame _m0 on (earlier frames are never read again)
        self._m0 = 0
        self._n = 0
        self._a = 0  # first frame not yet vocoded (the last cut)
        self._tail: np.ndarray | None = None  # the previous block's audio of the 2 * fade frames around _a

    @property
    def kept_frames(self) -> int:
        """Mel frames held (from the last block's context on: a long stream holds no more)."""
        return self._n - self._m0

    def add(self, mel: np.ndarray) -> None:
        """Append (n_mels, k) natural-log mel frames."""
        self._mel.append(np.asarray(mel, np.float32))
        self._n += mel.shape[1]

    def _vocode(self, lo: int, hi: int) -> np.ndarray:
        mel = np.concatenate(self._mel, axis=1) if len(self._mel) > 1 else self._mel[0]
        mel = mel[:, lo - self._m0:]  # later blocks start at or after lo (a stream keeps what it still reads)
        self._mel, self._m0 = [mel], lo
        if hasattr(self.v, "generate_at_numpy"):  # Griffin-Lim: numpy, no torch
            return self.v.generate_at_numpy(mel[:, : hi - lo], lo)
        import torch

        x = torch.from_numpy(np.ascontiguousarray(mel[:, : hi - lo]))[None]
        with torch.no_grad():
            wav = self.v(x)  # neural vocoders (Griffin-Lim took the numpy path above)
        return np.asarray(wav[0].cpu().numpy(), np.float32)

    def pop(self, final: bool = False) -> Iterator[np.ndarray]:
        """Audio pieces now complete, in order (after final=True: everything), each vocoded when
        the previous one has been taken."""
        c, f, hop = self.ctx, self.fade, self.hop
        while self._a < self._n:
            b = self._a + min(self.block, max(self.first, 2 * self._a))
            last = self._n < b + c
            if last and not final:
                break
            if last:
                b = self._n
            lo = max(0, self._a - c)
            wav = self._vocode(lo, b if last else b + c)
            i = lambda frame, lo=lo: (frame - lo) * hop  # noqa: E731 - wav's sample index of a mel frame
            start = self._a
            if self._tail is not None:
                w = np.linspace(0.0, 1.0, len(self._tail) + 2, dtype=np.float32)[1:-1]
                head = self._tail * (1 - w) + wav[i(start - f) : i(start + f)] * w
                start += f
            else:
                head = wav[:0]
            body = wav[i(start) : i(b if last else b - f)]
            self._tail = None if last else wav[i(b - f) : i(b + f)]
            self._a = b
            if len(head) + len(body):
                yield np.concatenate([head, body])


class BehaviourStream:
    """Iterate for events; see the module docstring. One stream, one motion sample.

    lead_s: when set, motion is made at most this far ahead of the listener's clock (started at
    the first audio piece), so a style change reaches the figure within lead_s of playback;
    None makes everything as fast as possible (tests, benchmarks, files).
    deadline_s: wall-clock budget; past it the stream raises StreamCancelled.
    timings: after the first chunk, its stages in seconds since iteration began (see _mark).
    """

    FIRST_MOTION = 1  # frames in the first motion block: early motion

    def __init__(self, synth, text: str, options: SynthesisOptions | None = None, *,
                 motion_block: int = 10, lead_s: float | None = None,
                 deadline_s: float | None = None) -> None:
        from text2behaviour.gesture.smoothing import StreamSmoother
        from text2behaviour.gesture.stream import MotionStream

        synth._need("tts", "vocoder", "gesture")
        o = synth.resolve(options)  # physical values clamped, as synthesize does (the JSON says so)
        synth = synth.for_voice(o.voice)  # the voice's TTS (loaded once per Synthesizer)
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
                                   style=o.style or None, style_units=o.style_units, timing=o.speech_timing)
        self.smoother = StreamSmoother(DEFAULT_SMOOTHING)  # as GestureModel.sample smooths
        self._planter = None  # the take's FootPlanter (False: the model does not move the legs)
        # the first motion block: FIRST_MOTION frames, which need `lookahead` more frames sampled;
        # the first audio block ends just past the audio under the last one's look-ahead
        self._first_raw = self.FIRST_MOTION + self.smoother.lookahead
        need = self.motion.reach_s(self._first_raw - 1) * synth.tts.melspec.fps
        self.vocoder = BlockVocoder(synth.vocoder, first_frames=int(np.ceil(need)) + BlockVocoder.FADE)
        self.timings: dict[str, float] = {}  # seconds from the start of iteration, see _mark
        self.motion_block, self.lead_s = max(1, int(motion_block)), lead_s
        self._deadline = None if deadline_s is None else time.monotonic() + deadline_s
        self._pending: tuple[dict, str] | None = None
        self._lock = threading.Lock()
        self._cancelled = False
        self._clock: float | None = None
        self._t0: float | None = None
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
        return {"type": "start", "schema_version": SCHEMA_VERSION, "sample_rate": self.sr, "fps": self.g.fps,
                "bvh_header": format_bvh(empty), "channels": empty.skeleton.n_channels,
                "style_names": list(self.g.style_names)}

    def __iter__(self) -> Iterator[dict[str, Any]]:
        self._t0, self._c0 = time.perf_counter(), time.thread_time()
        yield self.header()
        tts = self.synth.tts
        wavs, feats, mels, tokens, words = [], [], [], [], []
        state = {"samples": 0, "frames": 0, "mel": 0, "finished": True, "normalized": "", "pace": self.options.pace}
        # the mel the first audio block needs, decoded alone when that is quicker (a duration TTS)
        head = tts.first_frames(self.text, self.vocoder.first + self.vocoder.ctx, **self.opts)
        if head is not None:
            self._mark("tts")
            self.vocoder.add(head)
            yield from self._audio(self.vocoder.pop(), wavs, feats, state, final=False)
        skip = 0 if head is None else head.shape[1]  # frames of the first chunk the vocoder has
        for out in tts.stream(self.text, **self.opts):
            self._check()
            t0 = state["mel"] / tts.melspec.fps
            t1 = t0 + out.mel.shape[1] / tts.melspec.fps
            chunk = fold_tokens([{**t, "start": t["start"] + t0, "end": t["end"] + t0} for t in out.tokens], t1, t0)
            tokens += chunk
            words += [{**w, "start": w["start"] + t0, "end": w["end"] + t0} for w in out.words]
            state["finished"] &= out.finished
            state["normalized"] = out.normalized
            state["pace"] = float(getattr(out, "pace", state["pace"]))
            mel = out.mel
            if skip:  # the first frames as vocoded (the same decode, alone: equal to float rounding)
                mel = np.concatenate([head, mel[:, skip:]], axis=1)
            state["mel"] += mel.shape[1]
            mels.append(mel)
            self._mark("tts")
            vis = [v for v in visemes(chunk, t1) if v["end"] > t0]
            if vis:
                vis[0] = {**vis[0], "start": t0}
                yield {"type": "visemes", "schema_version": SCHEMA_VERSION, "start": t0, "end": t1, "visemes": vis}
            self.vocoder.add(mel[:, skip:])
            skip = 0
            yield from self._audio(self.vocoder.pop(), wavs, feats, state, final=False)
        yield from self._audio(self.vocoder.pop(final=True), wavs, feats, state, final=True)
        wav = np.concatenate(wavs) if wavs else np.zeros(0, np.float32)
        speech = SpeechResult(wav=wav, sample_rate=self.sr, mel=np.concatenate(mels, axis=1), tokens=tokens,
                              words=words, finished=bool(state["finished"]), normalized=state["normalized"],
                              pace=state["pace"])
        motions = np.concatenate(feats)[None]
        self.result = StreamResult(text=self.text, speech=speech, motions=motions, fps=self.g.fps,
                                   options=self.options, info=self.synth.describe(), synthesizer=self.synth)
        self.result.changes = self.changes
        yield {"type": "done", "schema_version": SCHEMA_VERSION, "duration_s": speech.duration_s,
               "n_frames": int(motions.shape[1]), "fps": self.g.fps, "sample_rate": self.sr,
               "finished": speech.finished, "effective_pace": speech.pace, "tokens": tokens, "words": words,
               "visemes": speech.visemes, "result": self.result}

    def _audio(self, pieces, wavs, feats, state, final: bool):
        for p in pieces:  # each piece goes out (and drives the motion) before the next is vocoded
            self._check()
            if self._clock is None:
                self._clock = time.monotonic()
            self._mark("vocoder")
            yield {"type": "audio", "schema_version": SCHEMA_VERSION, "start_sample": state["samples"],
                   "n_samples": len(p), "samples": p}
            state["samples"] += len(p)
            wavs.append(p)
            self.motion.add_audio(p)
            yield from self._motion(feats, state, final=False)
        if final and num_frames(state["samples"] / self.sr, self.g.fps) < 1:  # never an empty BVH
            yield from self._audio([np.zeros(int(np.ceil(self.sr / self.g.fps)), np.float32)], wavs, feats, state,
                                   final=False)
        if final:
            yield from self._motion(feats, state, final=True)

    def _motion(self, feats, state, final: bool):
        while not self.smoother.finished:
            self._check()
            with self._lock:
                pending, self._pending = self._pending, None
            if pending is not None:
                self.motion.set_style(*pending)
                f = self.motion.temperature_factor
                self.changes.append({"frame": self.motion.frame, "values": pending[0], "units": pending[1],
                                     **({"temperature_factor": f} if f != 1.0 and self.options.temperature else {})})
            if self.lead_s is not None and self._clock is not None:
                ahead = self.motion.frame / self.g.fps - (time.monotonic() - self._clock)
                if ahead > self.lead_s:
                    time.sleep(min(ahead - self.lead_s, 0.5))
                    continue
            raw = self.motion.generate(final=final, max_frames=self.motion_block if self.motion.frame
                                       else self._first_raw)
            if not len(raw) and not self.motion.finished:
                return
            block = self.smoother.push(raw, final=self.motion.finished)  # holds back `lookahead` frames
            if not len(block):
                continue
            feats.append(block)
            rows = self._rows(feats, len(block))
            self._mark("first_motion")
            yield {"type": "motion", "schema_version": SCHEMA_VERSION, "start_frame": state["frames"],
                   "n_frames": len(rows), "frames": rows}
            state["frames"] += len(block)

    def _mark(self, stage: str) -> None:
        """Record the first time `stage` is reached: tts (the first chunk's mel), vocoder (the first
        audio block, handed out at once), first_motion (the first motion block handed out; also
        first_motion_cpu, the CPU time this thread spent until then)."""
        if stage not in self.timings and self._t0 is not None:
            self.timings[stage] = time.perf_counter() - self._t0
            if stage == "first_motion":  # this thread's CPU time: about what a quiet machine takes
                self.timings["first_motion_cpu"] = time.thread_time() - self._c0

    def _rows(self, feats, k: int) -> np.ndarray:
        """(k, n_channels) BVH motion rows of the newest k frames."""
        if self._planter is None:  # the feet's contacts are held across blocks (gesture/feet.py)
            self._planter = self.g.foot_planter() or False
        if self.g.representation.velocity:  # the root integrates velocities: decode from the start
            rows = self.g.to_bvh(np.concatenate(feats), plant=False).motion[-k:]
            return self._planter(rows) if self._planter else rows
        return self.g.to_bvh(feats[-1], plant=self._planter).motion
