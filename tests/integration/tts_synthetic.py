"""Synthetic prepared TTS data for tests: each symbol is a fixed spectral shape held for a few frames."""

import warnings

import numpy as np

from text2behaviour.core.features import MelSpec
from text2behaviour.tts.data import write_prepared
from text2behaviour.tts.text.frontend import FrontendConfig, analyze
from text2behaviour.tts.text.symbols import default_symbols

TEXTS = [
    "So [breath] uh, I think that is right.",
    "Hello there, my friend.",
    "Um, we went home [breath] early.",
    "It is a fine day today!",
]

# twelve sentences: with four, a labelling shifted by whole tokens explains the data as well
MANY = [f"{a} {b} {c}." for a, b, c in zip(
    ["The cat", "A dog", "My friend", "Her brother", "This town", "Our teacher", "That bird", "Some people",
     "The river", "His car", "An old man", "The children"],
    ["saw", "found", "liked", "painted", "moved", "heard", "needed", "carried", "washed", "followed", "lost", "kept"],
    ["the red box", "a green hat", "seven apples", "the quiet house", "my small boat", "the long road",
     "a warm coat", "two brown shoes", "the big window", "some fresh bread", "a blue kite", "the heavy stone"],
    strict=True)]


def synthetic_items(texts=TEXTS, n_mels=80):
    table = default_symbols()
    rng = np.random.default_rng(0)
    shapes = rng.normal(-5.0, 2.0, size=(len(table), n_mels)).astype(np.float32)
    items = []
    for k, text in enumerate(texts):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            utt = analyze(text)
        cols = []
        for s in utt.symbols:
            i = table.id(s)
            cols += [shapes[i]] * (2 + i % 3)
        cols += [shapes[table.end_id]] * 2
        mel = np.stack(cols, axis=1) + rng.normal(0, 0.05, size=(n_mels, len(cols))).astype(np.float32)
        items.append({"id": f"utt{k}", "text": text, "normalized": utt.normalized, "tokens": utt.symbols, "mel": mel})
    return items


def write_synthetic(out, texts=TEXTS):
    return write_prepared(out, synthetic_items(texts), MelSpec(), FrontendConfig())


def pitched_items(texts=TEXTS, n_mels=80, seed=1, glide=0.0):
    """synthetic_items whose every token also has a pitch drawn at random (so the text cannot
    tell it) that shifts its spectrum along one fixed direction: pitch[t] = log(120 Hz) + 0.3 * u,
    mel[:, t] += 1.5 * u * direction, u ~ N(0, 1) per token; the end symbol is unvoiced (NaN).
    With `glide`, u also moves within each token: u + glide * v * (-1 .. 1 over its frames),
    v ~ N(0, 1) per token (a contour no per-token value describes)."""
    table = default_symbols()
    rng = np.random.default_rng(seed)
    direction = rng.normal(0.0, 1.0, size=n_mels).astype(np.float32)
    items = synthetic_items(texts, n_mels)
    for it in items:
        frames = [2 + table.id(s) % 3 for s in it["tokens"]]
        u = rng.normal(0.0, 1.0, size=len(frames)).astype(np.float32)
        v = rng.normal(0.0, 1.0, size=len(frames)).astype(np.float32)
        per_frame = np.concatenate([ui + glide * vi * np.linspace(-1.0, 1.0, f, dtype=np.float32)
                                    for ui, vi, f in zip(u, v, frames, strict=True)])
        it["mel"][:, : len(per_frame)] += 1.5 * direction[:, None] * per_frame[None, :]
        it["pitch"] = np.concatenate([np.log(120.0) + 0.3 * per_frame, np.full(2, np.nan)]).astype(np.float32)
    return items, direction


def write_pitched(out, texts=TEXTS, glide=0.0):
    items, direction = pitched_items(texts, glide=glide)
    write_prepared(out, items, MelSpec(), FrontendConfig())
    return direction
