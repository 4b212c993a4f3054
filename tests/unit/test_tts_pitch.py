"""The pitch path's frame F0 (tts/pitch.py): on the mel's frame grid, and the per-token mean."""

import numpy as np
import torch

from text2behaviour.core.features import MelSpec
from text2behaviour.tts.layers import token_pitch
from text2behaviour.tts.pitch import frame_log_f0


def test_frame_f0_follows_a_glide_on_the_mel_frame_grid():
    """A harmonic tone gliding 100 -> 300 Hz over 1 s: the F0 of frame k is the tone's at sample
    k * hop + hop / 2 (where MelSpec centres frame k), within 1.5 % (pyin's 0.25-semitone bins);
    silence after it is unvoiced."""
    spec = MelSpec()
    sr, hop = spec.sample_rate, spec.hop_length
    n = sr
    f = np.linspace(100, 300, n)
    phase = 2 * np.pi * np.cumsum(f) / sr
    tone = sum(np.sin(h * phase) / h for h in range(1, 6)) * 0.2
    audio = np.concatenate([tone, np.zeros(sr // 2)]).astype(np.float32)
    lf0 = frame_log_f0(audio, spec)
    assert lf0.shape == (len(audio) // hop,) == (spec.mel_numpy(audio).shape[1],)
    k = np.arange(5, n // hop - 5)
    true = f[k * hop + hop // 2]
    got = np.exp(lf0[k])
    assert np.isfinite(got).mean() > 0.95
    assert np.nanmax(np.abs(got / true - 1)) < 0.015
    # half a hop earlier (pyin's own centring) is off by ~0.6 % on this glide: the grid is checked
    err, early = np.nanmean(np.abs(got / true - 1)), np.nanmean(np.abs(got / f[k * hop] - 1))
    assert err < 0.6 * early, (err, early)
    assert np.isnan(lf0[n // hop + 10 :]).all()


def test_token_pitch_is_the_mean_over_voiced_frames_and_zero_without_any():
    a = torch.zeros(1, 6, 3)
    a[0, [0, 1, 2], 0] = 1
    a[0, [3, 4], 1] = 1
    a[0, 5, 2] = 1
    p = torch.tensor([[1.0, 2.0, 9.0, 4.0, 6.0, 7.0]])
    v = torch.tensor([[1.0, 1.0, 0.0, 1.0, 1.0, 0.0]])
    assert torch.allclose(token_pitch(p, v, a), torch.tensor([[1.5, 5.0, 0.0]]))
