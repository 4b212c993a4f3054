"""Text -> log-mel with a trained acoustic model: chunking, batched decoding, robust stopping, timings.

A duration-driven model (arch "durations") needs no stopping policy: it speaks each token for
its predicted number of frames, and its alignment and token timings are those durations.

Stopping (per chunk): the decoder stops when the stop gate fires AND the attention is on the
last tokens AND at least `min_read` of the tokens have been read (the monotone attention path
has passed them); it also stops if the attention has stayed on the last tokens for
`end_hold_steps` steps without the gate firing. A hard cap of `max_frames_per_token` frames per
token (plus a margin) ends runaway chunks; those are reported as not finished.

Long text is split into sentences and breath groups (and, when still too long, at clause
punctuation or word boundaries), decoded in length-sorted batches and joined with silences:
[pause=S] markup gives S seconds, sentence ends `sentence_pause_s`.
"""

from __future__ import annotations

import contextlib
import math
import os
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from text2behaviour.core.errors import ArtifactError, InputError
from text2behaviour.core.features import MelSpec
from text2behaviour.core.memory import release_memory
from text2behaviour.tts.decoding import DecodedChunk, decode_durations_prefix
from text2behaviour.tts.output import ChunkAttention, TTSOutput
from text2behaviour.tts.text.frontend import FrontendConfig, Token, analyze
from text2behaviour.tts.text.symbols import SymbolTable

__all__ = ["TTS", "TTSOutput", "ChunkAttention", "InferenceConfig", "Chunk", "split_chunks", "token_spans",
           "MAX_TEXT_CHARS", "max_text_chars"]

MAX_TEXT_CHARS = 50_000  # default limit on the text of one synthesis (env T2B_MAX_TEXT_CHARS)

_SENTENCE = {".", "!", "?", "…"}
_CLAUSE = {",", ";", ":", "—"}


@dataclass
class InferenceConfig:
    gate_threshold: float = 0.5
    min_read: float = 0.9  # fraction of tokens the attention must pass before a stop counts
    end_tail: int = 2  # "last tokens": argmax within the final end_tail + 1 positions (end symbol included)
    end_hold_steps: int = 10  # stop after this many steps on the last tokens even without the gate
    max_frames_per_token: float = 25.0  # cap: frames per input token ...
    cap_margin_frames: int = 40  # ... plus this margin
    max_chunk_tokens: int = 150
    min_chunk_tokens: int = 20  # do not split at a breath before this many tokens
    batch_size: int = 8
    sentence_pause_s: float = 0.25
    attend_min: float = 0.2  # a token counts as attended with this much total attention (or as argmax once)


@dataclass
class Chunk:
    """Token indices (into Utterance.tokens) decoded together, and the silence that follows."""

    tokens: list[int]
    pause_after_s: float = 0.0
    pause_token: int | None = None  # the [pause] token that the silence belongs to


def split_chunks(tokens: list[Token], cfg: InferenceConfig) -> list[Chunk]:
    """Split an utterance into chunks at pauses, sentence ends, breaths and (if long) clauses/words."""
    chunks: list[Chunk] = []
    cur: list[int] = []

    def close(pause: float = 0.0, pause_token: int | None = None) -> None:
        idx = _strip(cur, tokens)
        if idx and any(tokens[i].kind not in ("punct", "space") for i in idx):
            chunks.append(Chunk(idx, pause, pause_token))
        elif chunks and idx:
            chunks[-1].tokens.extend(idx)  # punctuation-only remainder joins the previous chunk
            chunks[-1].pause_after_s += pause
        elif pause > 0:
            chunks.append(Chunk([], pause, pause_token))
        cur.clear()

    for i, t in enumerate(tokens):
        if t.kind == "pause":
            close(t.duration or 0.0, i)
            continue
        if t.kind == "breath" and len(cur) >= cfg.min_chunk_tokens:
            close()
        cur.append(i)
        nxt = tokens[i + 1] if i + 1 < len(tokens) else None
        if t.kind == "punct" and t.symbol in _SENTENCE and not (nxt is not None and nxt.kind == "punct"):
            close(cfg.sentence_pause_s if nxt is not None else 0.0)
    close()
    out: list[Chunk] = []
    for c in chunks:
        out.extend(_split_long(c, tokens, cfg.max_chunk_tokens))
    return out


def _strip(idx: list[int], tokens: list[Token]) -> list[int]:
    idx = list(idx)
    while idx and tokens[idx[0]].kind == "space":
        idx.pop(0)
    while idx and tokens[idx[-1]].kind == "space":
        idx.pop()
    return idx


def _split_long(c: Chunk, tokens: list[Token], limit: int) -> list[Chunk]:
    if len(c.tokens) <= limit:
        return [c]
    mid = len(c.tokens) // 2
    best = None
    for kinds in (lambda t: t.kind == "punct" and t.symbol in _CLAUSE, lambda t: t.kind in ("space", "breath")):
        cands = [j for j in range(1, len(c.tokens) - 1) if kinds(tokens[c.tokens[j]])]
        central = [j for j in cands if len(c.tokens) / 4 <= j <= 3 * len(c.tokens) / 4]
        cands = central or cands  # prefer a cut in the middle half
        if cands:
            best = min(cands, key=lambda j: abs(j - mid))
            break
    cut = best if best is not None else mid
    if tokens[c.tokens[cut]].kind == "punct":
        cut += 1  # keep the comma with the left part
    left = Chunk(_strip(c.tokens[:cut], tokens))
    right = Chunk(_strip(c.tokens[cut:], tokens), c.pause_after_s, c.pause_token)
    return _split_long(left, tokens, limit) + _split_long(right, tokens, limit)


def token_spans(alignment: np.ndarray, n_tokens: int) -> tuple[np.ndarray, np.ndarray]:
    """(S, L) attention over decoder steps -> start/end step of each of the first n_tokens tokens.

    Uses the monotone path p_s = running max of argmax: token j spans [first s with p_s >= j,
    first s with p_s > j). Skipped tokens get a zero-length span where the path jumps.
    """
    s = alignment.shape[0]
    path = np.maximum.accumulate(alignment.argmax(axis=1)) if s else np.zeros(0, dtype=np.int64)
    j = np.arange(n_tokens)
    start = np.searchsorted(path, j, side="left")
    end = np.searchsorted(path, j, side="right")
    end = np.maximum(end, start)
    return np.minimum(start, s), np.minimum(end, s)


def _check_stats(stats: dict | None, n_mels: int) -> dict | None:
    """mel_mean / mel_std: n_mels finite numbers each (std positive), or no statistics."""
    if stats is None:
        return None
    for key in ("mel_mean", "mel_std"):
        v = stats.get(key)
        ok = isinstance(v, list) and len(v) == n_mels and all(
            isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) for x in v)
        if not ok or (key == "mel_std" and min(v) <= 0):
            raise InputError(f"stats.{key} must be {n_mels} finite numbers" + (" above 0" if key == "mel_std" else ""))
    return stats


def max_text_chars() -> int:
    """The text-length limit of one synthesis: $T2B_MAX_TEXT_CHARS, else MAX_TEXT_CHARS."""
    raw = os.environ.get("T2B_MAX_TEXT_CHARS", "").strip()
    if not raw:
        return MAX_TEXT_CHARS
    try:
        n = int(raw)
    except ValueError:
        n = 0
    if n < 1:
        raise InputError(f"T2B_MAX_TEXT_CHARS must be a positive whole number of characters, got {raw!r}")
    return n


class TTS:
    """A loaded acoustic model plus its symbol table, MelSpec, statistics and front-end settings.
    `model` is a torch module or a numpy runtime (tts/runtime.py, `engine` "numpy")."""

    def __init__(self, model, config, symbols: SymbolTable, melspec: MelSpec, stats: dict | None = None,
                 frontend: FrontendConfig | None = None, meta: dict | None = None, device: str = "cpu",
                 inference: InferenceConfig | None = None) -> None:
        self.engine = "numpy" if getattr(model, "numpy", False) else "torch"
        if self.engine == "torch":
            import torch

            self.model = model.to(device).eval()
            self.device = torch.device(device)
        else:
            self.model, self.device = model, "cpu"
        self.config = config
        self.symbols = symbols
        self.melspec = melspec
        self.stats = stats
        self.frontend = frontend or FrontendConfig()
        self.meta = meta or {}
        self.inference = inference or InferenceConfig()
        if stats is not None:
            self._mean = np.asarray(stats["mel_mean"], dtype=np.float32).reshape(-1, 1)
            self._std = np.asarray(stats["mel_std"], dtype=np.float32).reshape(-1, 1)
        else:
            self._mean = self._std = None
        self._stats_t = None  # the statistics as torch tensors, made on first use

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_model(cls, model, config, symbols: SymbolTable, melspec: MelSpec | None = None, **kw) -> TTS:
        return cls(model, config, symbols, melspec or MelSpec(), **kw)

    @classmethod
    def from_artifact(cls, path: str | Path, device: str = "cpu", engine: str = "auto") -> TTS:
        """engine: "numpy" (tts/runtime.py, no torch), "torch" (the torch module), or "auto":
        numpy when the arch has a numpy runtime and the device is the CPU."""
        from text2behaviour.core.artifacts import build_model, load_artifact
        from text2behaviour.core.config import from_dict
        from text2behaviour.core.errors import T2BError
        from text2behaviour.core.numpy_nn import choose_engine
        from text2behaviour.tts.archs import arch_of

        engine = choose_engine(engine, path, "tts", device, lambda c: arch_of(c).numpy, "TTS")
        art = load_artifact(path, kind="tts", device=device, numpy=engine == "numpy")
        art.require("symbols", "melspec", types={"symbols": list, "melspec": dict, "stats": dict, "frontend": dict})
        try:
            arch = arch_of(art.config)
            cfg = from_dict(arch.config_cls, art.config)
            symbols = SymbolTable(art.meta["symbols"])
            melspec = MelSpec.from_dict(art.meta["melspec"])
            fe = from_dict(FrontendConfig, art.meta.get("frontend", {}))
            stats = _check_stats(art.meta.get("stats"), cfg.n_mels)
        except (T2BError, TypeError, ValueError) as e:
            raise ArtifactError(f"{path}: invalid TTS metadata ({str(e).splitlines()[0]})") from e
        if len(symbols) != cfg.n_symbols or melspec.n_mels != cfg.n_mels:
            raise ArtifactError(f"{path}: the config ({cfg.n_symbols} symbols, {cfg.n_mels} mels) does not match the "
                                f"symbol table ({len(symbols)}) or MelSpec ({melspec.n_mels} mels)")
        if engine == "numpy":
            from text2behaviour.tts.runtime import DurationRuntime

            model = DurationRuntime.from_artifact(art, cfg)
        else:
            model = build_model(art, lambda: arch.model_cls(cfg), "TTS model")
        return cls(model, cfg, symbols, melspec, stats, fe, art.meta, device)

    # ------------------------------------------------------------------ helpers
    def denormalize(self, mel):
        """(B, n_mels, T) or (n_mels, T) model-space mel (numpy or torch) -> natural-log mel."""
        if self._mean is None:
            return mel
        if isinstance(mel, np.ndarray):
            return mel * self._std + self._mean
        if self._stats_t is None:
            import torch

            self._stats_t = tuple(torch.from_numpy(a).to(self.device) for a in (self._std, self._mean))
        return mel * self._stats_t[0] + self._stats_t[1]

    def _seeded(self, seed: int | None = None):
        """Context for decoding with the torch engine: no autograd and, given a seed, torch's RNG
        forked and seeded (the attention model's prenet dropout is on at inference); nothing
        for the numpy engine."""
        if self.engine == "numpy":
            return contextlib.nullcontext()
        import torch

        stack = contextlib.ExitStack()
        stack.enter_context(torch.no_grad())
        if seed is not None:
            stack.enter_context(torch.random.fork_rng(devices=[]))
            torch.manual_seed(seed)
        return stack

    @property
    def silence_value(self) -> float:
        return math.log(self.melspec.log_floor)

    @property
    def arch(self):
        """The TTSArch (tts/archs.py) of this model's config."""
        from text2behaviour.tts.archs import arch_of

        return arch_of(self.config)

    @property
    def has_durations(self) -> bool:
        """True for a model that scales its own durations (no attention, no stop gate)."""
        return self.arch.paces_itself

    def decode(self, seqs: list[list[int]], pace: float = 1.0, progress=None) -> list[DecodedChunk]:
        """Batched free-running decoding of id sequences (each ending in the end id), one
        DecodedChunk per sequence (tts/decoding.py), with the decoder of this model's arch.
        pace scales the predicted durations of a duration-driven model (> 1 faster); the
        attention model ignores it (synthesize time-scales its output instead).
        progress(done, total), when given, is called after each batch.
        """
        cfg = self.inference
        decode_batch = self.arch.decode
        results: list[DecodedChunk | None] = [None] * len(seqs)
        order = sorted(range(len(seqs)), key=lambda i: len(seqs[i]))
        with self._seeded():
            for b0 in range(0, len(order), cfg.batch_size):
                idx = order[b0 : b0 + cfg.batch_size]
                batch = [seqs[i] for i in idx]
                res = decode_batch(self, batch, pace)
                for i, r in zip(idx, res, strict=False):
                    results[i] = r
                release_memory()  # long texts: batches grow, freed ones must not pile up (core/memory.py)
                if progress is not None:
                    progress(min(b0 + cfg.batch_size, len(seqs)), len(seqs))
        return results  # type: ignore[return-value]

    # ------------------------------------------------------------------ synthesis
    def synthesize(self, text: str, breaths: str = "marked", fillers: str = "marked", pace: float = 1.0,
                   seed: int = 0, progress=None) -> TTSOutput:
        """Text -> TTSOutput. pace > 1 speaks faster (a duration model scales its durations by
        1 / pace; the attention model time-scales its mel). progress(done, total) per batch of chunks."""
        utt, chunks, pace = self._plan(text, breaths, fillers, pace, seed)
        speech = [c for c in chunks if c.tokens]
        seqs = [self.symbols.encode([utt.tokens[i].symbol for i in c.tokens]) for c in speech]
        with self._seeded(seed):  # prenet dropout is on at inference: make it reproducible
            decoded = _drain(self.decode(seqs, pace, progress))
        return self._join(utt, chunks, decoded, 1.0 if self.arch.paces_itself else pace)

    def _plan(self, text: str, breaths: str, fillers: str, pace: float, seed: int):
        if not (isinstance(pace, (int, float)) and 0.25 <= pace <= 4.0):
            raise InputError(f"pace must be between 0.25 and 4, got {pace!r}")
        limit = max_text_chars()
        if len(text) > limit:
            raise InputError(f"text has {len(text)} characters, more than the limit of {limit} for one synthesis "
                             "(split it, or raise the limit with T2B_MAX_TEXT_CHARS)")
        utt = analyze(text, breaths=breaths, fillers=fillers, seed=seed, voice=self.frontend.voice,
                      config=self.frontend)
        if utt.rate != 1.0:  # SSML <prosody rate>
            pace = pace * utt.rate
            if not 0.25 <= pace <= 4.0:
                raise InputError(f"pace {pace / utt.rate:g} x SSML rate {utt.rate:g} must stay between 0.25 and 4")
        return utt, split_chunks(utt.tokens, self.inference), pace

    def stream(self, text: str, breaths: str = "marked", fillers: str = "marked", pace: float = 1.0,
               seed: int = 0) -> Iterator[TTSOutput]:
        """One TTSOutput per chunk (sentence, breath group or pause) in order, decoded when
        asked for: its mel ends with the silence after the chunk, its tokens and words are the
        chunk's, timed from the chunk's start. Chunk i seeds the prenet dropout with seed + i."""
        utt, chunks, pace = self._plan(text, breaths, fillers, pace, seed)
        for i, c in enumerate(chunks):
            decoded = []
            if c.tokens:
                with self._seeded(seed + i):
                    decoded = self.decode([self.symbols.encode([utt.tokens[j].symbol for j in c.tokens])], pace)
            out = self._join(utt, [c], iter(decoded), 1.0 if self.arch.paces_itself else pace)
            keep = set(c.tokens) | ({c.pause_token} if c.pause_token is not None else set())
            out.tokens = [t for j, t in enumerate(out.tokens) if j in keep]
            ids = sorted({t["word"] for t in out.tokens if t.get("word") is not None and t["word"] >= 0})
            out.words = [{"text": utt.words[w], "start": min(t["start"] for t in out.tokens if t["word"] == w),
                          "end": max(t["end"] for t in out.tokens if t["word"] == w)} for w in ids]
            yield out

    def first_frames(self, text: str, n_frames: int, breaths: str = "marked", fillers: str = "marked",
                     pace: float = 1.0, seed: int = 0):
        """(n_mels, n_frames) mel: the start of stream(...)'s first chunk, decoding only as many
        frames as they need, so a stream's first audio comes early; None when that saves
        nothing (a model without durations, a first chunk that is silent or not longer)."""
        rf = getattr(self.model, "receptive_field", None)
        if not self.arch.paces_itself or rf is None:
            return None
        utt, chunks, pace = self._plan(text, breaths, fillers, pace, seed)
        if not chunks or not chunks[0].tokens:
            return None
        seq = self.symbols.encode([utt.tokens[j].symbol for j in chunks[0].tokens])
        with self._seeded(seed):  # as stream seeds chunk 0
            mel, total = decode_durations_prefix(self, seq, n_frames + rf, pace)
        return mel[:, :n_frames] if total > n_frames + rf else None

    def _join(self, utt, chunks: list[Chunk], decoded, pace: float) -> TTSOutput:
        """Concatenate the decoded chunks and the silences between them; token timings as
        per-token frame spans and a per-frame token index (memory linear in the text length)."""
        fps, r, n_tok = self.melspec.fps, self.config.r, len(utt.tokens)
        mels, frame_tokens, attention = [], [], []
        start = np.zeros(n_tok)
        end = np.zeros(n_tok)
        frame = 0
        finished = True
        info = []
        for c in chunks:
            if c.tokens:
                d = next(decoded)
                n = len(c.tokens)
                idx = np.asarray(c.tokens, dtype=np.int64)
                ok = d.stopped and d.read >= n - 1 and d.coverage == 1.0
                finished &= ok
                t = d.mel.shape[1]
                a = d.alignment  # (S, L) incl. end symbol; one-hot for a duration model
                st, en = token_spans(a, n)
                start[idx], end[idx] = frame + st * r, frame + en * r
                w = a[:, :n]
                ft = np.where(w.sum(axis=1) > 0, idx[w.argmax(axis=1)], -1) if len(a) and n else np.zeros(0, np.int64)
                ft = np.repeat(ft, r)
                if not self.has_durations:  # a duration model's one-hot rows are frame_token itself
                    attention.append(ChunkAttention(frame, idx, np.ascontiguousarray(w, dtype=np.float32), r))
                frame_tokens.append(_fit(ft, t))
                mels.append(d.mel)
                frame += t
                info.append({"tokens": n, "frames": int(t), "stopped": bool(d.stopped),
                             "coverage": d.coverage, "finished": bool(ok)})
            k = int(round(c.pause_after_s * fps))
            if k:
                mels.append(np.full((self.config.n_mels, k), self.silence_value, dtype=np.float32))
                frame_tokens.append(np.full(k, -1 if c.pause_token is None else c.pause_token, dtype=np.int64))
                if c.pause_token is not None:
                    start[c.pause_token], end[c.pause_token] = frame, frame + k
                frame += k
        # tokens outside any chunk (stripped spaces) sit at the boundary before the next token
        covered = np.zeros(n_tok, dtype=bool)
        for c in chunks:
            covered[c.tokens] = True
            if c.pause_token is not None:
                covered[c.pause_token] = True
        nxt = frame
        for i in range(n_tok - 1, -1, -1):
            if covered[i]:
                nxt = start[i]
            else:
                start[i] = end[i] = nxt
        mel = np.concatenate(mels, axis=1) if mels else np.zeros((self.config.n_mels, 0), np.float32)
        frame_token = np.concatenate(frame_tokens) if frame_tokens else np.zeros(0, np.int64)
        del mels, frame_tokens  # the parts: only the joined arrays stay
        source = None
        if pace != 1.0 and mel.shape[1]:
            mel, source = _time_scale(mel, pace)
            frame_token = frame_token[source]
            start, end = start / pace, end / pace
        total = mel.shape[1]
        tokens = [{**t.to_json(), "start": float(start[i] / fps), "end": float(end[i] / fps)}
                  for i, t in enumerate(utt.tokens)]
        spans: dict[int, list[float]] = {}
        for tk, t in zip(tokens, utt.tokens, strict=True):
            if t.word is not None:
                sp = spans.setdefault(t.word, [tk["start"], tk["end"]])
                sp[0], sp[1] = min(sp[0], tk["start"]), max(sp[1], tk["end"])
        words = [{"text": w, "start": spans[wi][0], "end": spans[wi][1]}
                 for wi, w in enumerate(utt.words) if wi in spans]
        return TTSOutput(mel=mel.astype(np.float32, copy=False), tokens=tokens, words=words,
                         frame_token=frame_token.astype(np.int32), duration_s=total / fps, finished=bool(finished),
                         normalized=utt.normalized, chunks=info, attention=attention, frame_source=source)


def _drain(items: list):
    """Yield the items of a list, dropping the list's reference to each as it goes (a long
    text's decoded chunks are freed one by one while they are joined, not all at the end)."""
    for i in range(len(items)):
        item, items[i] = items[i], None
        yield item


def _fit(a: np.ndarray, n: int) -> np.ndarray:
    """Trim or pad a per-frame token array to n frames (-1: frames of no token, e.g. the end symbol's)."""
    if len(a) >= n:
        return a[:n]
    return np.concatenate([a, np.full(n - len(a), -1, dtype=np.int64)])


def _time_scale(mel: np.ndarray, pace: float) -> tuple[np.ndarray, np.ndarray]:
    """Resample (n_mels, T) to round(T / pace) frames (linear); also returns the nearest source
    frame of each output frame (per-frame timings follow it)."""
    t = mel.shape[1]
    t2 = max(1, int(round(t / pace)))
    src = np.clip((np.arange(t2) + 0.5) * pace - 0.5, 0, t - 1)
    lo = np.floor(src).astype(int)
    hi = np.minimum(lo + 1, t - 1)
    frac = (src - lo).astype(np.float32)
    out = mel[:, lo] * (1 - frac) + mel[:, hi] * frac
    return out.astype(np.float32), np.rint(src).astype(np.int64)


