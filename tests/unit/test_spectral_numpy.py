"""Numpy Griffin-Lim (core/spectral_numpy.py) against the torch reference (core/spectral.py)."""

import numpy as np
import pytest
import torch

from text2behaviour.core import spectral as S
from text2behaviour.core import spectral_numpy as N
from text2behaviour.core.errors import InputError
from text2behaviour.core.features import MelSpec
from text2behaviour.core.spectral import GriffinLimConfig
from text2behaviour.vocoder import base
from text2behaviour.vocoder import griffinlim as gl
from text2behaviour.vocoder.griffinlim import GriffinLimVocoder

SPECS = [MelSpec(), MelSpec(n_fft=512, hop_length=128, win_length=400, n_mels=40), MelSpec(power=2.0)]


def _mel(spec: MelSpec, t: int, seed: int = 0) -> np.ndarray:
    """A log-mel of a chirp plus noise, so every band has structure."""
    rng = np.random.default_rng(seed)
    n = t * spec.hop_length
    x = np.sin(2 * np.pi * np.cumsum(np.linspace(100, 3000, n)) / spec.sample_rate) * 0.5
    x = (x + 0.05 * rng.standard_normal(n)).astype(np.float32)
    return spec.mel_numpy(x)


@pytest.mark.parametrize("seed", [0, 7, 2**32 - 1])
def test_uniform_draw_is_torch_rand(seed):
    want = torch.rand((3, 513, 41), generator=torch.Generator().manual_seed(seed)).numpy().ravel()
    assert np.array_equal(N.torch_uniform(seed, want.size), want)


@pytest.mark.parametrize("spec", SPECS)
def test_stft_pair_and_mel_inversion_match_torch(spec):
    y = np.random.default_rng(1).standard_normal(3000).astype(np.float32)
    zt = S.stft(torch.from_numpy(y)[None], spec)[0].numpy().T
    z = N.stft(y, spec)
    assert z.shape == zt.shape and np.abs(z - zt).max() <= 1e-5 * np.abs(zt).max()
    assert np.abs(N.istft(z, spec) - S.istft(torch.from_numpy(zt.T.copy())[None], spec)[0].numpy()).max() < 1e-5
    env = S.window_envelope(spec, 11).numpy()
    assert np.abs(N.window_envelope(spec, 11) - env).max() <= 1e-6
    mel = _mel(spec, 30)
    for inv in ("nnls", "pinv"):
        want = S.mel_to_linear(torch.from_numpy(mel)[None], spec, inv)[0].numpy().T
        got = N.mel_to_linear(mel, spec, inv)
        q = spec.power  # compared before the root: a 1/power root magnifies rounding near zero
        assert np.abs(got**q - want**q).max() <= 2e-5 * (want**q).max(), inv


@pytest.mark.parametrize("spec", SPECS)
@pytest.mark.parametrize("n", [100, 5000])
def test_log_mel_matches_melspec(spec, n):
    """Both sides of the floor, and a signal shorter than min_samples."""
    y = (np.random.default_rng(n).standard_normal(n) * 0.3).astype(np.float32)
    y[: n // 2] = 0  # silence: mel values at the floor
    want, got = spec.mel_numpy(y), N.log_mel(y, spec)
    assert got.shape == want.shape == (spec.n_mels, spec.num_frames(n))
    assert np.abs(got - want).max() <= 2e-5 * np.abs(want).max()
    assert n < 1000 or (want <= np.log(spec.log_floor) + 1e-6).any()


@pytest.mark.parametrize("cfg", [GriffinLimConfig(n_iter=3), GriffinLimConfig(n_iter=3, momentum=0.0),
                                 GriffinLimConfig(n_iter=0, init="zeros"), GriffinLimConfig(n_iter=0),
                                 GriffinLimConfig(n_iter=3, block=16, seed=5)])
def test_griffin_lim_matches_torch(cfg):
    """Few iterations: Griffin-Lim's iterations amplify float32 rounding (32 of them turn a 1e-7
    difference into ~1e-3 of the peak), so the tight bound holds where that has not happened."""
    spec = MelSpec()
    mel = _mel(spec, 60)
    want = S.mel_to_wav(mel, spec, cfg)
    got = N.mel_to_wav(mel, spec, cfg)
    assert got.shape == want.shape == (60 * spec.hop_length,) and got.dtype == np.float32
    assert np.abs(got - want).max() <= 2e-5 * np.abs(want).max()


@pytest.mark.parametrize("spec, t, chunk, momentum, n_iter", [
    (MelSpec(), 60, 128, 0.99, 4), (MelSpec(), 300, 128, 0.99, 3), (MelSpec(), 256, 128, 0.99, 2),
    (MelSpec(), 257, 64, 0.0, 2), (MelSpec(), 2, 4, 0.99, 3), (MelSpec(), 5, 4, 0.5, 0),
    (MelSpec(n_fft=512, hop_length=128, win_length=400, n_mels=40), 97, 10, 0.99, 3),
    (MelSpec(n_fft=1024, hop_length=512, n_mels=40), 33, 2, 0.9, 3)])
def test_tiled_griffin_lim_block_is_bit_identical_to_the_whole_block_loop(spec, t, chunk, momentum, n_iter):
    """The tiles' loop (tile edges inside and at the ends, tiles shorter than the overlap, one
    hop per half frame) does the same operations on the same values as whole-block arrays."""
    rng = np.random.default_rng(t)
    f = spec.n_fft // 2 + 1
    mag = np.abs(rng.standard_normal((t, f))).astype(np.float32)
    mag[:, :3] = 0  # bins that stay at zero, below and above the ones that do not
    mag[:, -(f // 4) :] = 0
    ang = rng.uniform(0, 2 * np.pi, (t, f))
    c0 = np.ascontiguousarray(np.cos(ang) + 1j * np.sin(ang), dtype=np.complex64)
    want = N._griffin_lim_block_plain(mag, c0, spec, n_iter, momentum)
    got = N.griffin_lim_block(mag, c0, spec, n_iter, momentum, chunk=chunk)
    assert got.shape == want.shape == (t * spec.hop_length,) and got.dtype == np.float32
    assert np.array_equal(got, want)
    assert not np.array_equal(got, N._griffin_lim_block_plain(mag, c0, spec, n_iter + 1, momentum))


@pytest.mark.parametrize("zero_runs, spans", [
    ([(0, 40)], [(37, 300)]), ([(0, 2)], [(0, 300)]), ([(297, 300)], [(0, 300)]),
    ([(120, 136)], [(0, 123), (133, 300)]),
    ([(120, 137), (140, 160)], [(0, 123), (134, 143), (157, 300)]), ([(100, 115)], [(0, 300)]),
    ([(0, 30), (60, 76), (270, 300)], [(27, 63), (73, 273)]), ([(1, 299)], [(0, 4), (296, 300)])])
def test_griffin_lim_block_skips_silent_frames_bit_identically(zero_runs, spans):
    """Split at runs of SILENT_RUN (16) or more zero frames and trimmed at the ends, keeping 3
    zero frames either side (runs shorter than 16 inside, one frame left between two runs, two
    zero frames at an end): the same signal, to the bit, as computing every frame."""
    spec, t = MelSpec(), 300
    rng = np.random.default_rng(len(zero_runs))
    mag = np.abs(rng.standard_normal((t, spec.n_fft // 2 + 1))).astype(np.float32)
    for a, b in zero_runs:
        mag[a:b] = 0
    ang = rng.uniform(0, 2 * np.pi, mag.shape)
    c0 = np.ascontiguousarray(np.cos(ang) + 1j * np.sin(ang), dtype=np.complex64)
    assert N.active_spans(mag, 3) == spans
    want = N._griffin_lim_block_plain(mag, c0, spec, 4, 0.99)
    assert np.array_equal(N.griffin_lim_block(mag, c0, spec, 4, 0.99, chunk=64), want)


def test_griffin_lim_block_skips_silent_frames_bit_identically_at_high_overlap():
    """n_fft / hop = 16: a part keeps 15 zero frames either side, so a run of 17 zero frames
    (over SILENT_RUN, under twice the reach) must not split the block."""
    spec, t = MelSpec(n_fft=1024, hop_length=64, n_mels=40), 120
    rng = np.random.default_rng(5)
    mag = np.abs(rng.standard_normal((t, spec.n_fft // 2 + 1))).astype(np.float32)
    mag[40:57] = 0
    mag[80:112] = 0
    c0 = np.exp(1j * rng.uniform(0, 2 * np.pi, mag.shape)).astype(np.complex64)
    want = N._griffin_lim_block_plain(mag, c0, spec, 3, 0.99)
    assert np.array_equal(N.griffin_lim_block(mag, c0, spec, 3, 0.99), want)
    assert N.active_spans(mag, 15, 30) == [(0, 95), (97, 120)]


def test_silent_frame_spans_need_their_reach_of_zero_frames():
    """With one zero frame too few either side (reach 2 for n_fft / hop = 4), the parts' signal
    is not the block's: the reach the split keeps is what makes it exact."""
    spec, t = MelSpec(), 120
    rng = np.random.default_rng(3)
    mag = np.abs(rng.standard_normal((t, spec.n_fft // 2 + 1))).astype(np.float32)
    mag[40:80] = 0
    c0 = np.exp(1j * rng.uniform(0, 2 * np.pi, mag.shape)).astype(np.complex64)
    want = N._griffin_lim_block_plain(mag, c0, spec, 4, 0.99)
    out = np.zeros(t * spec.hop_length, np.float32)
    for a, b in N.active_spans(mag, 2):
        out[a * 256 : b * 256] = N._griffin_lim_tiled(mag[a:b], c0[a:b], spec, 4, 0.99)
    assert N.active_spans(mag, 3) == [(0, 43), (77, 120)]
    assert not np.array_equal(out, want) and np.abs(out - want).max() > 1e-4 * np.abs(want).max()


@pytest.mark.parametrize("floor_db", [-90.0, -40.0])
def test_mel_inversion_floor_zeroes_the_frames_below_it_in_both_engines(floor_db):
    spec = MelSpec()
    mel = _mel(spec, 30)
    mel[:, 10:14] = np.log(spec.log_floor)  # digital silence
    mel[:, 20:22] -= 6.0  # quieter, not silent
    want = S.mel_to_linear(torch.from_numpy(mel)[None], spec, "nnls", 8, floor_db)[0].numpy().T
    got = N.mel_to_linear(mel, spec, "nnls", 8, floor_db)
    plain = N.mel_to_linear(mel, spec, "nnls", 8)
    below = plain.max(axis=1) < S.silence_threshold(spec, floor_db)
    assert below[10:14].all() and not below[:10].any()
    assert not got[below].any() and not want[below].any()
    assert np.array_equal(got[~below], plain[~below])
    assert np.abs(got - want).max() <= 2e-5 * np.abs(want).max()


def test_silence_threshold_is_a_sines_peak_magnitude():
    spec = MelSpec()
    n = 40 * spec.hop_length
    k = 64  # a bin centre
    x = (10 ** (-20 / 20) * np.sin(2 * np.pi * k * np.arange(n) / spec.n_fft)).astype(np.float32)
    peak = np.abs(N.stft(x, spec))[5:-5, k].max()
    assert abs(peak / S.silence_threshold(spec, -20.0) - 1) < 1e-3
    for bad in (3.0, False, "-90"):
        with pytest.raises(InputError, match="floor_db"):
            GriffinLimConfig(floor_db=bad)


def test_tiled_griffin_lim_block_of_a_silent_block_is_silent():
    spec, t = MelSpec(), 40
    c0 = np.ones((t, spec.n_fft // 2 + 1), np.complex64)
    got = N.griffin_lim_block(np.zeros(c0.shape, np.float32), c0, spec, 3, 0.99)
    assert got.shape == (t * spec.hop_length,) and not got.any()


def test_zero_phase_start_agrees_to_the_rounding_its_undefined_phases_amplify():
    """From zero phase the frames are symmetric and many bins nearly vanish, where c / |c| turns
    float32 rounding into O(1) phase changes: 2e-4 of the peak after one iteration."""
    spec, cfg = MelSpec(), GriffinLimConfig(n_iter=1, init="zeros")
    mel = _mel(spec, 60)
    want = S.mel_to_wav(mel, spec, cfg)
    assert np.abs(N.mel_to_wav(mel, spec, cfg) - want).max() <= 1e-3 * np.abs(want).max()


def test_the_tolerance_catches_a_changed_momentum():
    spec, cfg = MelSpec(), GriffinLimConfig(n_iter=3)
    mel = _mel(spec, 60)
    want = S.mel_to_wav(mel, spec, cfg)
    got = N.mel_to_wav(mel, spec, GriffinLimConfig(n_iter=3, momentum=0.98))
    assert np.abs(got - want).max() > 1e-3 * np.abs(want).max()


def test_default_griffin_lim_agrees_to_rounding_amplified_by_its_iterations():
    spec = MelSpec()
    mel = _mel(spec, 120, seed=3)
    want = S.mel_to_wav(mel, spec)
    got = N.mel_to_wav(mel, spec)
    assert np.abs(got - want).max() <= 2e-3 * np.abs(want).max()


def test_vocoder_numpy_path_blocks_like_the_torch_path(monkeypatch):
    """Mels longer than BLOCK_FRAMES: cut at the same frames, each block from its own phase draw."""
    monkeypatch.setattr(base, "BLOCK_FRAMES", 40)
    monkeypatch.setattr(gl, "BLOCK_FRAMES", 40)
    voc = GriffinLimVocoder(config=GriffinLimConfig(n_iter=2))
    mel = _mel(voc.melspec, 130, seed=2)
    with torch.no_grad():
        want = voc(torch.from_numpy(mel)[None])[0].numpy()
    got = voc.vocode_numpy(mel)
    assert got.shape == want.shape and np.abs(got - want).max() <= 2e-5 * np.abs(want).max()
    assert np.abs(got).max() <= 1.0


@pytest.mark.parametrize("mel, msg", [(np.zeros((79, 5)), "mel has 79 bands"), (np.zeros(80), "expected a"),
                                      (np.full((80, 3), np.nan), "NaN"), (np.zeros((80, 0)), "no frames")])
def test_bad_mels_are_one_line_input_errors(mel, msg):
    with pytest.raises(InputError, match=msg):
        GriffinLimVocoder().vocode_numpy(mel)
