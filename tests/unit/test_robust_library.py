"""Library-level robustness: long numerals, long runs, capitalised fillers, linear-memory timings,
the text-length limit, block-wise vocoding."""

import os

import numpy as np
import pytest
import torch

from text2behaviour.core.errors import InputError
from text2behaviour.core.features import MelSpec
from text2behaviour.tts.chunks import max_text_chars
from text2behaviour.tts.inference import TTS
from text2behaviour.tts.model import Tacotron, TacotronConfig
from text2behaviour.tts.text.frontend import analyze
from text2behaviour.tts.text.normalize import normalize
from text2behaviour.tts.text.numbers import number, ordinal
from text2behaviour.tts.text.symbols import default_symbols
from text2behaviour.vocoder.base import block_bounds
from text2behaviour.vocoder.griffinlim import GriffinLimConfig, GriffinLimVocoder

SYMS = default_symbols()


@pytest.mark.parametrize("text", ["7" * 5000, "$" + "7" * 5000, "7" * 5000 + "th", "7" * 5000 + "%",
                                  "3." + "7" * 5000, "7," * 3000, "7" * 5000 + " km"])
def test_numerals_beyond_the_int_digit_limit_are_read_digit_by_digit(text):
    out, _ = normalize(text)
    assert out.count("seven") >= 3000 and "thousand" not in out


def test_long_numbers_read_without_int():
    assert number("1" + "0" * 20) == "one " + " ".join(["zero"] * 20)
    assert number("0012") == "twelve" and ordinal("21") == "twenty-first"


def test_runs_without_spaces_are_cut_and_reported():
    out, warn = normalize("a" * 450 + " end")
    assert out.split() == ["a" * 200, "a" * 200, "a" * 50, "end"]
    assert any("450 characters" in w for w in warn)


@pytest.mark.parametrize("text,filler", [("UM, I think so.", "[um]"), ("WELL UH NO", "[uh]"),
                                         ("Erm, UHM yes", "[um]")])
def test_capitalised_fillers_are_filler_tokens(text, filler):
    utt = analyze(text)
    assert any(t.kind == "filler" and t.symbol == filler for t in utt.tokens)
    assert "you" not in utt.words  # not spelt out as the initialism 'U-M'


def test_initialisms_are_still_spelt():
    assert normalize("The FBI and the ER")[0] == "The eff bee eye and the ee ar"


def _tiny_tts():
    torch.manual_seed(0)
    cfg = TacotronConfig.preset("tiny", n_symbols=len(SYMS), r=2)
    return TTS.from_model(Tacotron(cfg).eval(), cfg, SYMS, MelSpec())


def test_frame_tokens_agree_with_the_dense_alignment():
    out = _tiny_tts().synthesize("Hello there [breath] um, how are you? [pause=0.5] Fine.", pace=0.8)
    dense = out.alignment
    assert dense.shape == (out.mel.shape[1], len(out.tokens)) == (len(out.frame_token), len(out.tokens))
    rows = dense.sum(1) > 0
    assert np.array_equal(np.flatnonzero(out.frame_token >= 0), np.flatnonzero(rows))
    assert np.array_equal(dense[rows].argmax(1), out.frame_token[rows])
    pause = next(i for i, t in enumerate(out.tokens) if t["kind"] == "pause")
    assert (out.frame_token == pause).sum() == pytest.approx(0.5 / 0.8 * MelSpec().fps, abs=2)


def test_text_length_limit_is_configurable_and_clean(monkeypatch):
    tts = _tiny_tts()
    monkeypatch.setenv("T2B_MAX_TEXT_CHARS", "20")
    assert max_text_chars() == 20
    with pytest.raises(InputError, match="21 characters, more than the limit of 20.*T2B_MAX_TEXT_CHARS"):
        tts.synthesize("a" * 21)
    monkeypatch.setenv("T2B_MAX_TEXT_CHARS", "lots")
    with pytest.raises(InputError, match="T2B_MAX_TEXT_CHARS must be a positive"):
        tts.synthesize("hello")


def test_block_bounds_cut_at_the_quietest_frame():
    mel = torch.zeros(1, 80, 1000)
    mel[..., 850] = -20.0  # a silence inside the last quarter of the first block
    b = block_bounds(mel, 900)
    assert b == [(0, 850), (850, 1000)]
    assert block_bounds(mel, 1000) == [(0, 1000)]
    long = block_bounds(torch.randn(1, 80, 10_000), 1024)
    assert long[0][0] == 0 and long[-1][1] == 10_000 and all(b - a <= 1024 for a, b in long)
    assert all(x[1] == y[0] for x, y in zip(long, long[1:], strict=False))


def test_blockwise_vocoding_keeps_the_length(monkeypatch):
    from text2behaviour.vocoder import base

    voc = GriffinLimVocoder(config=GriffinLimConfig(n_iter=2))
    mel = torch.full((1, 80, 300), -5.0)
    monkeypatch.setattr(base, "BLOCK_FRAMES", 100)
    wav = voc(mel)
    assert wav.shape == (1, 300 * voc.hop_length) and torch.isfinite(wav).all()


def test_release_memory_gives_freed_heap_pages_back():
    """The resident set keeps freed heap holes (a live block above them pins the heap's top)
    until release_memory hands their pages back."""
    from text2behaviour.core.memory import release_memory

    def rss_mb() -> float:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20

    if not os.path.exists("/proc/self/statm") or not release_memory():
        pytest.skip("needs glibc and /proc")
    blocks = [np.ones(8192) for _ in range(1000)]  # 64 KiB each: heap, not mmap; 62.5 MiB
    pin = np.ones(8192)  # noqa: F841  (keeps the heap's top in use)
    del blocks
    before = rss_mb()
    assert release_memory()
    assert before - rss_mb() > 40, (before, rss_mb())
