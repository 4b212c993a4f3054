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
