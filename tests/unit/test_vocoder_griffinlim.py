import math

import numpy as np
import pytest
import torch

from text2behaviour.core import spectral as gl
from text2behaviour.core.errors import InputError
from text2behaviour.core.features import MelSpec
from text2behaviour.core.spectral import GriffinLimConfig, spectral_convergence
from text2behaviour.vocoder import load_vocoder
from text2behaviour.vocoder.griffinlim import GriffinLimVocoder

SR = 22050
SPEC = MelSpec()
# Measured: correct fast Griffin-Lim (32 iterations) gives 0.08-0.09 here; no phase retrieval
# gives ~0.6, a half-hop misalignment 0.17-0.32, a missing window normalisation ~0.5.
BOUND = 0.12


def chirp(n=SR):
    t = torch.arange(n, dtype=torch.float64) / SR
    f0, f1 = 200.0, 4000.0
    return (0.5 * torch.sin(2 * math.pi * (f0 * t + (f1 - f0) / 2 * t**2))).float()


def vowel(n=SR):
    """Harmonic source (f0 120 Hz with 3 Hz vibrato) through /a/-like formants 700/1200/2600 Hz."""
    t = torch.arange(n, dtype=torch.float64) / SR
    f0 = 120 + 10 * torch.sin(2 * math.pi * 3 * t)
    phase = 2 * math.pi * torch.cumsum(f0, 0) / SR
    x = torch.zeros(n, dtype=torch.float64)
    for k in range(1, 62):
        fk = 120.0 * k
        amp = sum(math.exp(-(((fk - f) / bw) ** 2)) for f, bw in [(700, 130), (1200, 150), (2600, 250)]) + 0.02
        x += amp * torch.sin(k * phase)
    return (0.5 * x / x.abs().max()).float()


def mel_sc(ref, est):
    """Spectral convergence of the (linear) mel spectrograms of two waveforms."""
    return float(spectral_convergence(torch.exp(SPEC.mel(ref[None])), torch.exp(SPEC.mel(est[None])))[0])


@pytest.mark.parametrize("signal", [chirp, vowel], ids=["chirp", "vowel"])
def test_reconstruction_under_bound_and_broken_variants_fail(signal, monkeypatch):
    x = signal()
    voc = GriffinLimVocoder()
    mel = SPEC.mel(x[None])
    y = voc(mel)[0]
    assert y.shape[0] == mel.shape[-1] * SPEC.hop_length
    good = mel_sc(x, y)
    assert good < BOUND
    # Broken 1: no phase retrieval (random phase, zero iterations).
    assert mel_sc(x, GriffinLimVocoder(config=GriffinLimConfig(n_iter=0))(mel)[0]) > BOUND
    # Broken 2: output misaligned by half a hop (a framing/padding bug).
    assert mel_sc(x, torch.roll(y, SPEC.hop_length // 2)) > BOUND
    # Broken 3: overlap-add without dividing by the summed squared window.
    monkeypatch.setattr(gl, "window_envelope", lambda spec, t, device=None, dtype=None: torch.ones(t * spec.hop_length))
    assert mel_sc(x, voc(mel)[0]) > BOUND


def test_momentum_beats_plain_griffin_lim_at_equal_iterations():
    x = vowel()
    mel = SPEC.mel(x[None])
    fast = GriffinLimVocoder(config=GriffinLimConfig(n_iter=8, momentum=0.99))(mel)[0]
    plain = GriffinLimVocoder(config=GriffinLimConfig(n_iter=8, momentum=0.0))(mel)[0]
    assert mel_sc(x, fast) < mel_sc(x, plain)


def test_stft_istft_round_trip_is_exact_with_melspec_framing():
    x = torch.randn(2, 40 * SPEC.hop_length, generator=torch.Generator().manual_seed(1)) * 0.1
    z = gl.stft(x, SPEC)
    assert torch.allclose(z.abs(), SPEC.magnitude(x), atol=1e-4)
    assert torch.allclose(gl.istft(z, SPEC), x, atol=1e-5)


@pytest.mark.parametrize("frames", [2, 3, 17, 64])
def test_output_length_is_frames_times_hop(frames):
    mel = torch.full((2, 80, frames), -5.0)
    assert GriffinLimVocoder(config=GriffinLimConfig(n_iter=2))(mel).shape == (2, frames * 256)


def test_nnls_is_non_negative_and_objective_decreases():
    mel = SPEC.mel(vowel()[None])
    basis = SPEC._basis_tensor("cpu", torch.float32)
    errs = []
    for k in (0, 2, 8, 32):
        s = gl.mel_to_linear(mel, SPEC, "nnls", k)
        assert (s >= 0).all()
        errs.append(float(torch.linalg.vector_norm(basis @ s - torch.exp(mel))))
    assert errs == sorted(errs, reverse=True) and errs[-1] < 0.2 * errs[0]
    assert (gl.mel_to_linear(mel, SPEC, "pinv") >= 0).all()


def test_other_melspec_and_batch_and_numpy():
    spec = MelSpec(sample_rate=16000, n_fft=512, hop_length=128, win_length=512, n_mels=40, fmax=7600)
    voc = load_vocoder("griffinlim", melspec=spec, n_iter=16)
    assert voc.sample_rate == 16000 and voc.melspec is spec
    x = vowel(16000)
    out = voc.vocode_numpy(spec.mel_numpy(x.numpy()))
    assert out.dtype == np.float32 and out.shape == (125 * 128,) and np.abs(out).max() <= 1.0
    batch = torch.stack([spec.mel(x), spec.mel(x * 0.5)])
    y = voc(batch)
    assert y.shape == (2, 125 * 128)


def test_bad_inputs_raise_clear_errors():
    voc = GriffinLimVocoder()
    with pytest.raises(InputError, match="80"):
        voc(torch.zeros(1, 40, 10))
    with pytest.raises(InputError, match="shape"):
        voc(torch.zeros(80, 10))
    with pytest.raises(InputError, match="NaN"):
        voc(torch.full((1, 80, 4), float("nan")))
    with pytest.raises(InputError, match="momentum"):
        load_vocoder("griffinlim", momentum=1.5)
    with pytest.raises(InputError, match="unknown option"):
        load_vocoder("griffinlim", iterations=3)


@pytest.mark.parametrize("n_fft, hop", [(1024, 256), (1024, 300)])  # the fast path and the fold fallback
def test_overlap_add_and_envelope_equal_fold(n_fft, hop):
    spec = MelSpec(n_fft=n_fft, hop_length=hop, win_length=n_fft)
    frames = torch.randn(2, n_fft, 37, generator=torch.Generator().manual_seed(0))
    length = n_fft + hop * 36
    ref = torch.nn.functional.fold(frames, (1, length), (1, n_fft), stride=(1, hop)).reshape(2, length)
    assert torch.equal(gl._overlap_add(frames, hop), ref)
    win = gl._full_window(spec, "cpu", torch.float32)
    env = torch.nn.functional.fold((win * win)[None, :, None].expand(1, n_fft, 37), (1, length), (1, n_fft),
                                   stride=(1, hop)).reshape(length)[spec.pad : spec.pad + 37 * hop]
    assert torch.equal(gl.window_envelope(spec, 37), env.clamp_min(1e-8))


def _gl(mag, block, n_iter=8):
    return gl.griffin_lim(mag, SPEC, n_iter, 0.99, "random", torch.Generator().manual_seed(5), block)


def test_blocks_equal_the_whole_signal_so_there_is_no_seam(monkeypatch):
    x = torch.cat([vowel(SR // 2), chirp(SR // 2), vowel(SR // 2)])  # 129 frames
    mag = gl.mel_to_linear(SPEC.mel(x[None]), SPEC)
    whole = _gl(mag, None)
    peak = float(whole.abs().max())
    for block in (16, 40, 64):  # block edges at many places, including inside the chirp
        blocked = _gl(mag, block)
        assert blocked.shape == whole.shape
        assert float((blocked - whole).abs().max()) <= 1e-5 * peak, block
    # The context is what makes the blocks agree: with too little, the block edges show.
    monkeypatch.setattr(gl, "block_context", lambda spec, n_iter: 2)
    bad = _gl(mag, 40)
    hop = SPEC.hop_length
    edges = torch.cat([torch.arange(e * hop - hop, e * hop + hop) for e in (40, 80, 120)])
    assert float((bad - whole)[0, edges].abs().max()) > 1e-2 * peak
    with pytest.raises(InputError, match="block"):
        _gl(mag, 0)
    with pytest.raises(InputError, match="block"):
        GriffinLimConfig(block=0)


def _reference_block(mag, c, spec, n_iter, momentum):
    """Fast Griffin-Lim as the formula reads, on (B, F, T) tensors with the public STFT pair."""
    env = gl.window_envelope(spec, mag.shape[-1])
    prev = None
    for _ in range(n_iter):
        t = gl.stft(gl.istft(mag * torch.sgn(c), spec, env), spec)
        c = t if prev is None or momentum == 0 else t + momentum * (t - prev)
        prev = t
    return gl.istft(mag * torch.sgn(c), spec, env)


@pytest.mark.parametrize("n_fft, hop, win, momentum, init", [
    (1024, 256, 1024, 0.99, "random"), (1024, 300, 1024, 0.99, "random"), (512, 128, 400, 0.99, "random"),
    (1024, 256, 1024, 0.0, "zeros"), (1024, 256, 1024, 0.5, "zeros")])
def test_block_equals_the_formula_exactly(n_fft, hop, win, momentum, init):
    """_griffin_lim_block works in another memory layout with in-place steps: the same values."""
    spec = MelSpec(n_fft=n_fft, hop_length=hop, win_length=win, n_mels=40, fmax=7600)
    x = torch.stack([vowel(SR // 4), chirp(SR // 4)])
    mag = gl.mel_to_linear(spec.mel(x), spec)
    g = torch.Generator().manual_seed(1)
    c = (torch.polar(torch.ones_like(mag), torch.rand(mag.shape, generator=g) * 6.28) if init == "random"
         else torch.ones_like(mag, dtype=torch.complex64))
    want = _reference_block(mag, c, spec, 6, momentum)
    got = gl._griffin_lim_block(mag, c, spec, 6, momentum)
    assert (want - _reference_block(mag, c, spec, 5, momentum)).abs().max() > 1e-4  # iterations matter
    assert torch.equal(got, want), f"max |diff| {(got - want).abs().max():.3g}"


def test_block_context_covers_the_iterations():
    assert gl.block_context(SPEC, 32) == 4 * 34
    assert gl.block_context(MelSpec(n_fft=1024, hop_length=300, win_length=1024), 8) == 4 * 10
