import numpy as np
import pytest

from text2behaviour.core.errors import InputError
from text2behaviour.gesture.stream import MotionStream


def _speechlike(seconds, sr, seed=0):
    t = np.arange(int(round(seconds * sr))) / sr
    env = 0.5 + 0.5 * np.sin(2 * np.pi * 1.3 * t)
    return (env * np.random.default_rng(seed).normal(0, 0.1, len(t))).astype(np.float32)


def _stream(gm, wav, sr, cuts, **kw):
    ms = MotionStream(gm, sr, **kw)
    parts, sizes = [], []
    for a, b in zip([0, *cuts], [*cuts, len(wav)], strict=True):
        ms.add_audio(wav[a:b])
        out = ms.generate()
        sizes.append(len(out))
        parts.append(out)
    parts.append(ms.generate(final=True))
    assert ms.finished and len(ms.generate(final=True)) == 0
    return np.concatenate(parts), sizes


@pytest.mark.parametrize("sr, cuts", [(22050, [9000, 20000, 41000]), (16000, [100, 30000])])
def test_stream_equals_offline_sampling(gm, sr, cuts):
    wav = _speechlike(3.1, sr)
    # the stream does not smooth its output; sampling does by default
    offline = gm.sample(wav, sr, seed=5, temperature=0.8, style={"height": 0.7}, smoothing=0)[0]
    streamed, sizes = _stream(gm, wav, sr, cuts, seed=5, temperature=0.8, style={"height": 0.7})
    assert streamed.shape == offline.shape == (round(3.1 * 20), gm.representation.dim)
    assert np.abs(streamed - offline).max() < 1e-4
    # frame k comes out once the audio under its last look-ahead frame (k + 6) / fps, plus the
    # half analysis window (512 / 16000 s) and the resampler margin (0.05 s), has arrived
    have = np.cumsum(np.diff([0, *cuts, len(wav)])) / sr
    expect = [max(0, sum((k + 6) / 20 + 0.032 + 0.05 <= h for k in range(62))) for h in have]
    assert np.cumsum(sizes).tolist() == expect


def test_a_long_stream_keeps_only_the_audio_it_still_reads(gm):
    """Each call analyses the audio near its new frames only: over a 20 s take fed in 0.25 s
    pieces the stream holds at most ~a second of audio (so time and memory grow linearly with the
    take), and still gives offline sampling's frames."""
    sr = 22050
    wav = _speechlike(20.0, sr, seed=3)
    ms = MotionStream(gm, sr, seed=2, temperature=0.8)
    parts, held = [], []
    for a in range(0, len(wav), sr // 4):
        ms.add_audio(wav[a : a + sr // 4])
        parts.append(ms.generate())
        held.append(ms.kept_s)
    parts.append(ms.generate(final=True))
    offline = gm.sample(wav, sr, seed=2, temperature=0.8, smoothing=0)[0]
    assert np.abs(np.concatenate(parts) - offline).max() < 1e-4
    assert max(held) < 1.0 and held[-1] > 0.25  # what the look-ahead and the window still need


def test_style_change_applies_from_the_next_frame(gm):
    sr = 16000
    wav = _speechlike(3.0, sr)
    ms = MotionStream(gm, sr, seed=1, style={"height": 0.1})
    ms.add_audio(wav[:32000])
    first = ms.generate()
    ms.set_style({"height": 0.95})
    ms.add_audio(wav[32000:])
    rest = ms.generate(final=True)
    same = gm.sample(wav, sr, seed=1, style={"height": 0.1}, smoothing=0)[0]
    n = len(first)
    assert n > 5 and np.abs(first - same[:n]).max() < 1e-4  # before the change: untouched
    assert np.abs(rest[0] - same[n]).max() > 1e-3  # the very next frame follows the new style
    with pytest.raises(InputError, match="unknown style 'loud'"):
        ms.set_style({"loud": 0.3})


def test_stream_errors(gm):
    with pytest.raises(InputError, match="temperature"):
        MotionStream(gm, 16000, temperature=-1)
    ms = MotionStream(gm, 16000)
    assert ms.generate().shape == (0, gm.representation.dim)
    ms.add_audio(np.zeros(8000, np.float32))
    assert len(ms.generate(final=True)) == 10
    with pytest.raises(InputError, match="finished"):
        ms.add_audio(np.zeros(10, np.float32))
