import numpy as np
import pytest

from text2behaviour.core.errors import AudioError
from text2behaviour.gesture.control import (
    ControlConfig,
    context_windows,
    resample_period,
    silence_features,
    speech_features,
)


@pytest.mark.parametrize("sr", [16000, 22050, 48000])
def test_length_floor_and_timing(sr):
    dur = 2.37
    n = int(round(dur * sr))
    wav = np.zeros(n, np.float32)
    t = np.arange(n) / sr
    burst = (t >= 1.0) & (t < 1.5)
    wav[burst] = 0.5 * np.sin(2 * np.pi * 440 * t[burst])
    f = speech_features(wav, sr, fps=20)
    assert f.shape == (round(dur * 20), 27) and f.dtype == np.float32
    assert np.isfinite(f).all()
    assert np.allclose(f[:10], np.log(1e-5))  # silence = the floor, not -inf
    loud = f.max(1) > np.log(1e-3)
    frames = np.nonzero(loud)[0]
    # frames whose 64 ms window overlaps the burst: centres within 1.0-0.032 .. 1.5+0.032 s
    assert frames.min() in (19, 20) and frames.max() in (30, 31)


def test_energy_pitch_and_silence_vector():
    sr = 16000
    t = np.arange(sr) / sr
    wav = (0.3 * np.sin(2 * np.pi * 200 * t)).astype(np.float32)
    cfg = ControlConfig(energy=True, pitch=True)
    f = speech_features(wav, sr, fps=20, cfg=cfg)
    assert f.shape == (20, 29)
    assert np.abs(f[3:17, 28] - np.log2(2.0)).max() < 0.05  # 200 Hz -> log2(200/100)
    assert np.abs(f[3:17, 27] - np.log(0.3 / np.sqrt(2) * np.sqrt(0.375))).max() < 0.05
    sil = silence_features(cfg)
    assert np.allclose(speech_features(np.zeros(8000, np.float32), sr, 20, cfg), sil)


def test_offset_and_explicit_length():
    sr = 16000
    rng = np.random.default_rng(0)
    wav = rng.normal(0, 0.1, sr * 2).astype(np.float32)
    a = speech_features(wav, sr, fps=60)
    b = speech_features(wav, sr, fps=20, offset_s=1 / 60)
    assert np.allclose(a[1::3][: len(b) - 1], b[:-1], atol=1e-4)
    assert speech_features(wav, sr, fps=20, n_frames=55).shape[0] == 55  # padded past the end
    with pytest.raises(AudioError, match="NaN"):
        speech_features(np.array([0.0, np.nan]), sr)


@pytest.mark.parametrize("sr", [16000, 22050, 24000, 44100])
def test_a_part_of_a_take_gives_the_whole_takes_features(sr):
    """A stream analyses only the audio near its new frames (gesture/stream.py): frames first.. of
    the part from sample `start` (a multiple of the resampling period, 0.05 s + half a window
    before the first frame's centre) equal the whole take's."""
    rng = np.random.default_rng(sr)
    wav = (rng.normal(0, 0.1, int(3.3 * sr)) * np.repeat(rng.random(33) > 0.4, -(-int(3.3 * sr) // 33))[
        : int(3.3 * sr)]).astype(np.float32)
    whole = speech_features(wav, sr, fps=20, n_frames=70)
    p = resample_period(sr, ControlConfig())
    assert p == {16000: 1, 22050: 441, 24000: 3, 44100: 441}[sr]
    for first in (7, 31, 52):
        start = int((first / 20 - 0.032 - 0.05) * sr) // p * p
        part = speech_features(wav[start:], sr, fps=20, n_frames=70 - first, first=first, start=start)
        assert np.abs(part - whole[first:]).max() < 1e-4
        if sr != 16000:  # a part that starts off the resampling grid would be shifted: refused
            with pytest.raises(AudioError, match="cannot be analysed alone"):
                speech_features(wav[start + 1:], sr, fps=20, first=first, start=start + 1)
    # too little lead-in before the first frame: the part's own edge shows (so the margin matters)
    late = int((31 / 20) * sr) // p * p
    assert np.abs(speech_features(wav[late:], sr, 20, n_frames=39, first=31, start=late) - whole[31:]).max() > 0.1


def test_context_windows_pad_at_both_ends():
    f = np.arange(12, dtype=np.float32).reshape(6, 2)
    w = context_windows(f, 2, 3, pad=np.array([-1, -1]))
    assert w.shape == (6, 6, 2)
    assert np.array_equal(w[0, 2], f[0]) and np.array_equal(w[0, :2], -np.ones((2, 2)))
    assert np.array_equal(w[5, 3:], -np.ones((3, 2))) and np.array_equal(w[3, 0], f[1])
