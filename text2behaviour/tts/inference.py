"""Text -> log-mel with a trained acoustic model: the TTS (loading, batched decoding, synthesis,
streaming by chunk); the plan of chunks is tts/chunks.py, joining them with timings tts/join.py.

A duration-driven model (arch "durations") needs no stopping policy: it speaks each token for
its predicted number of frames, and its alignment and token timings are those durations.

Stopping (per chunk): the decoder stops when the stop gate fires AND the attention is on the
last tokens AND at least `min_read` of the tokens have been read (the monotone attention path
has passed them); it also stops if the attention has stayed on the last tokens for
`end_hold_steps` steps without the gate firing. A hard cap of `max_frames_per_token` frames per
token (plus a margin) ends runaway chunks; those are reported as not finished.
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from text2behaviour.core.errors import ArtifactError, InputError
from text2behaviour.core.features import MelSpec
from text2behaviour.core.memory import release_memory
from text2behaviour.tts.chunks import plan_chunks
from text2behaviour.tts.configs import InferenceConfig
from text2behaviour.tts.decoding import DecodedChunk, decode_durations_prefix
from text2behaviour.tts.join import drain, join_chunks
from text2behaviour.tts.output import ChunkAttention, TTSOutput
from text2behaviour.tts.text.frontend import FrontendConfig
from text2behaviour.tts.text.symbols import SymbolTable

__all__ = ["TTS", "TTSOutput", "ChunkAttention", "InferenceConfig"]


def _check_griffinlim(meta: dict) -> dict:
    """The artifact's Griffin-Lim options for this voice (`griffinlim`: harmonics true/false,
    n_iter 1..MAX_ITERS, init random/harmonic; each optional), or ValueError naming what is wrong."""
    from text2behaviour.core.spectral import MAX_ITERS

    g = meta.get("griffinlim", {})
    ok = (isinstance(g, dict) and set(g) <= {"harmonics", "n_iter", "init"}
          and isinstance(g.get("harmonics", False), bool) and g.get("init", "random") in ("random", "harmonic"))
    n = g.get("n_iter", 1) if isinstance(g, dict) else None
    if not ok or isinstance(n, bool) or not isinstance(n, int) or not 1 <= n <= MAX_ITERS:
        raise ValueError(f"griffinlim must be an object with a true/false harmonics, n_iter 1..{MAX_ITERS} and "
                         f"init random or harmonic, got {g!r}")
    return dict(g)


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



class TTS:
    """A loaded acoustic model plus its symbol table, MelSpec, statistics and front-end settings.
    `model` is a torch module or a numpy runtime (tts/runtime.py, `engine` "numpy")."""

    def __init__(self, model, config, symbols: SymbolTable, melspec: MelSpec, stats: dict | None = None,
                 frontend: FrontendConfig | None = None, meta: dict | None = None, device: str = "cpu",
                 inference: InferenceConfig | None = None, refiner=None) -> None:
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
        self.refiner = refiner  # tts/refiner.RefinerRuntime: each decoded chunk's model-space mel refined
        if stats is not None:
            self._mean = np.asarray(stats["mel_mean"], dtype=np.float32).reshape(-1, 1)
            self._std = np.asarray(stats["mel_std"], dtype=np.float32).reshape(-1, 1)
        else:
            self._mean = self._std = None
        self._stats_t = None  # the statistics as torch tensors, made on first use
        self._min_by_id: dict[int, float] | None = None  # min_frames' table, made on first use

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
            _check_griffinlim(art.meta)
        except (T2BError, TypeError, ValueError) as e:
            raise ArtifactError(f"{path}: invalid TTS metadata ({str(e).splitlines()[0]})") from e
        if len(symbols) != cfg.n_symbols or melspec.n_mels != cfg.n_mels:
            raise ArtifactError(f"{path}: the config ({cfg.n_symbols} symbols, {cfg.n_mels} mels) does not match the "
                                f"symbol table ({len(symbols)}) or MelSpec ({melspec.n_mels} mels)")
        from text2behaviour.tts.refiner import refiner_from_artifact

        refiner = refiner_from_artifact(art, cfg.n_mels)  # its tensors leave art: the model never sees them
        if refiner is not None and not arch.paces_itself:
            raise ArtifactError(f"{path}: a mel refiner needs the duration model (arch 'durations')")
        if engine == "numpy":
            from text2behaviour.tts.runtime import DurationRuntime

            model = DurationRuntime.from_artifact(art, cfg)
        else:
            model = build_model(art, lambda: arch.model_cls(cfg), "TTS model")
        return cls(model, cfg, symbols, melspec, stats, fe, art.meta, device, refiner=refiner)

    # ------------------------------------------------------------------ helpers
    def min_frames(self, seq: list[int]) -> np.ndarray | None:
        """(N,) float32 the fewest frames each id of `seq` may last (InferenceConfig.min_token_s at
        this MelSpec's frame rate; 1 for the others), or None when none of them has a minimum."""
        if self._min_by_id is None:
            rate = self.melspec.sample_rate / self.melspec.hop_length
            self._min_by_id = {self.symbols.id(s): float(np.ceil(sec * rate))
                               for s, sec in self.inference.min_token_s.items() if s in self.symbols}
        if not any(i in self._min_by_id for i in seq):
            return None
        return np.array([self._min_by_id.get(i, 1.0) for i in seq], np.float32)

    @property
    def griffinlim(self) -> dict:
        """The Griffin-Lim options this voice asks for (the artifact's `griffinlim`, set per voice by
        measurement: harmonics, core/harmonics.py's sharpening, and n_iter; {} when absent)."""
        return dict(self.meta.get("griffinlim") or {})

    @property
    def harmonics(self) -> bool:
        """Whether Griffin-Lim should sharpen this model's voiced frames (False when not asked)."""
        return bool(self.griffinlim.get("harmonics", False))

    def refine(self, mel: np.ndarray) -> np.ndarray:
        """(n_mels, T) model-space mel of one decoded chunk -> refined by the artifact's mel refiner
        (unchanged without one)."""
        return mel if self.refiner is None else self.refiner.refine(mel)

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
                   seed: int = 0, progress=None, limit_s: float | None = None, why: str = "") -> TTSOutput:
        """Text -> TTSOutput. pace > 1 speaks faster (a duration model scales its durations by
        1 / pace; the attention model time-scales its mel). progress(done, total) per batch of chunks.
        A text whose planned audio would pass `limit_s` seconds (default: the output limit,
        core.limits) is refused before decoding (tts.chunks.plan_chunks)."""
        utt, chunks, pace = plan_chunks(text, self.frontend, self.inference, breaths, fillers, pace, seed,
                                        limit_s, why)
        speech = [c for c in chunks if c.tokens]
        seqs = [self.symbols.encode([utt.tokens[i].symbol for i in c.tokens]) for c in speech]
        with self._seeded(seed):  # prenet dropout is on at inference: make it reproducible
            decoded = drain(self.decode(seqs, pace, progress))
        out = join_chunks(self, utt, chunks, decoded, 1.0 if self.arch.paces_itself else pace)
        out.pace = pace  # with the SSML rate (plan_chunks): what the output JSON records
        return out

    def stream(self, text: str, breaths: str = "marked", fillers: str = "marked", pace: float = 1.0,
               seed: int = 0) -> Iterator[TTSOutput]:
        """One TTSOutput per chunk (sentence, breath group or pause) in order, decoded when
        asked for: its mel ends with the silence after the chunk, its tokens and words are the
        chunk's, timed from the chunk's start. Chunk i seeds the prenet dropout with seed + i."""
        utt, chunks, pace = plan_chunks(text, self.frontend, self.inference, breaths, fillers, pace, seed)
        for i, c in enumerate(chunks):
            decoded = []
            if c.tokens:
                with self._seeded(seed + i):
                    decoded = self.decode([self.symbols.encode([utt.tokens[j].symbol for j in c.tokens])], pace)
            out = join_chunks(self, utt, [c], iter(decoded), 1.0 if self.arch.paces_itself else pace)
            out.pace = pace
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
        if self.refiner is not None:  # the refined frames depend on the refiner's reach too
            rf += self.refiner.cfg.steps * self.refiner.cfg.reach
        utt, chunks, pace = plan_chunks(text, self.frontend, self.inference, breaths, fillers, pace, seed)
        if not chunks or not chunks[0].tokens:
            return None
        seq = self.symbols.encode([utt.tokens[j].symbol for j in chunks[0].tokens])
        with self._seeded(seed):  # as stream seeds chunk 0
            mel, total = decode_durations_prefix(self, seq, n_frames + rf, pace)
        return mel[:, :n_frames] if total > n_frames + rf else None

