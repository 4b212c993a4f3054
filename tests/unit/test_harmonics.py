"""core/harmonics.py: the harmonic sieve's pitch, the sharpening of a smoothed mel, its locality
(blocks with context equal the whole), and where it is switched on (the TTS artifact, the
Synthesizer's Griffin-Lim)."""

import math

import numpy as np
import pytest

from text2behaviour.core import spectral_numpy as sn
from text2behaviour.core.errors import ArtifactError, InputError
from text2behaviour.core.features import MelSpec
from text2behaviour.core.filters import gaussian_smooth
from text2behaviour.core.harmonics import frame_f0, sharpen
from text2behaviour.core.spectral import GriffinLimConfig

SPEC = MelSpec(n_mels=256, fmax=8000.0)
SR = SPEC.sample_rate


def _vowel(f0_hz, seconds=1.0, vibrato=0.0):
    """A harmonic source at f0 (optionally with 3 Hz vibrato of +-vibrato Hz) through /a/-like formants."""
    t = np.arange(int(seconds * SR)) / SR
    f0 = f0_hz + vibrato * np.sin(2 * math.pi * 3 * t)
    phase = 2 * math.pi * np.cumsum(f0) / SR
    x = np.zeros_like(t)
    for k in range(1, int(7000 / f0_hz)):
        fk = f0_hz * k
        amp = sum(math.exp(-(((fk - f) / bw) ** 2)) for f, bw in [(700, 130), (1200, 150), (2600, 250)]) + 0.02
        x += amp * np.sin(k * phase)
    return (0.3 * x / np.abs(x).max()).astype(np.float32), f0


def _mag(mel):
    return sn.mel_to_linear(mel, SPEC, "nnls", 8, -90.0)


def _contrast(mag, f0):
    """Mean log ratio of the magnitude at the harmonics k f0 to the valleys (k + 1/2) f0, below 3 kHz."""
    k = np.arange(1, int(3000 / f0))
    b = SR / SPEC.n_fft
    at = lambda f: mag[:, np.rint(f / b).astype(int)]  # noqa: E731
    return float(np.mean(np.log(at(k * f0) + 1e-6) - np.log(at((k + 0.5) * f0) + 1e-6)))


@pytest.mark.parametrize("f0", [110.0, 180.0, 260.0])
def test_the_sieve_finds_the_pitch_not_a_multiple(f0):
    wav, _ = _vowel(f0)
    mel = sn.log_mel(wav, SPEC)
    est = frame_f0(_mag(mel), SPEC)[3:-3]
    assert np.isfinite(est).all()
    assert np.abs(np.log(est / f0)).max() < 0.03  # 2 f0 or 3 f0 would be 0.69 / 1.1 away


def test_the_sieve_follows_a_vibrato_and_calls_noise_and_silence_unvoiced():
    wav, f0 = _vowel(120.0, vibrato=8.0)
    mel = sn.log_mel(wav, SPEC)
    est = frame_f0(_mag(mel), SPEC)
    centres = (np.arange(mel.shape[1]) * SPEC.hop_length + SPEC.hop_length // 2).clip(0, len(f0) - 1)
    err = np.abs(np.log(est[3:-3] / f0[centres][3:-3]))
    assert np.nanmax(err) < 0.03
    # noise, raw and smoothed across bands as a regression TTS renders it: mostly no pitch (its
    # chance peaks pass the score now and then, but rarely at the same pitch in two frames: 29 % of
    # the smoothed noise's frames unvoiced without that continuity rule, 65 % with it). The
    # sharpening is for TTS mels, switched on by the TTS artifact, never for `t2b vocode`.
    noise = sn.log_mel((0.1 * np.random.default_rng(0).standard_normal(SR)).astype(np.float32), SPEC)
    for m in (noise, gaussian_smooth(noise, 1.5, axis=0).astype(np.float32)):
        assert np.isnan(frame_f0(_mag(m), SPEC)).mean() > 0.55
    silent = np.full((256, 20), math.log(SPEC.log_floor), np.float32)
    assert np.isnan(frame_f0(_mag(silent), SPEC)).all()


def test_sharpening_restores_the_harmonics_of_a_smoothed_mel_and_keeps_its_levels():
    wav, _ = _vowel(120.0)
    mel = sn.log_mel(wav, SPEC)
    smooth = gaussian_smooth(mel, 1.5, axis=0).astype(np.float32)  # a regression TTS's blur, across bands
    mag, sharp, exact = _mag(smooth), None, _mag(mel)
    sharp = sharpen(mag, smooth, SPEC)
    c_exact, c_smooth, c_sharp = (_contrast(m[5:-5], 120.0) for m in (exact, mag, sharp))
    assert c_smooth < 0.5 * c_exact and c_sharp > c_smooth + 0.25 * (c_exact - c_smooth)
    # each region above the lowest keeps the smoothed mel's level within 2 dB (32-band groups; the
    # lowest, 0-390 Hz, loses the smoothing's spill below the pitch)
    lv = lambda m: np.log(np.maximum(SPEC.mel_basis() @ m.T, 1e-9))  # noqa: E731
    grp = lambda x: x.reshape(8, 32, -1).mean(1)  # noqa: E731
    assert np.abs(grp(lv(sharp)) - grp(lv(mag)))[1:, 5:-5].max() < math.log(10 ** (2 / 20))
    # an unvoiced frame comes out exactly as it went in
    noise = sn.log_mel((0.1 * np.random.default_rng(1).standard_normal(SR // 2)).astype(np.float32), SPEC)
    both = np.concatenate([smooth, gaussian_smooth(noise, 1.5, axis=0).astype(np.float32)], axis=1)
    bm = _mag(both)
    unvoiced = np.isnan(frame_f0(bm, SPEC))
    assert unvoiced[mel.shape[1] + 3 :].sum() > 10
    assert np.array_equal(sharpen(bm, both, SPEC)[unvoiced], bm[unvoiced])


def test_sharpening_is_local_a_block_with_one_frame_of_context_equals_the_whole():
    wav, _ = _vowel(140.0, seconds=1.5, vibrato=6.0)
    mel = gaussian_smooth(sn.log_mel(wav, SPEC), 1.0, axis=0).astype(np.float32)
    mag = _mag(mel)
    whole = sharpen(mag, mel, SPEC)
    a, b = 40, 90
    part = sharpen(mag[a - 1 : b + 1], mel[:, a - 1 : b + 1], SPEC)[1:-1]
    np.testing.assert_allclose(part, whole[a:b], rtol=1e-5, atol=1e-7)


def test_griffin_lim_with_harmonics_numpy_equals_torch_and_blocks_equal_the_whole():
    import torch

    from text2behaviour.pipeline.stream import BlockVocoder
    from text2behaviour.vocoder.griffinlim import GriffinLimVocoder

    wav, _ = _vowel(120.0, seconds=1.2, vibrato=5.0)
    mel = gaussian_smooth(sn.log_mel(wav, SPEC), 1.0, axis=0).astype(np.float32)
    on = GriffinLimVocoder(SPEC, GriffinLimConfig(n_iter=4, harmonics=True))
    off = GriffinLimVocoder(SPEC, GriffinLimConfig(n_iter=4))
    y_np = on.vocode_numpy(mel)
    y_t = on(torch.from_numpy(mel)[None])[0].numpy()
    assert np.abs(y_np - y_t).max() <= 1e-3 * np.abs(y_t).max()
    assert np.abs(y_np - off.vocode_numpy(mel)).max() > 0.05 * np.abs(y_np).max()  # it does something
    ctx = on.stream_context
    bv = BlockVocoder(on, first_frames=30, block_frames=40, ctx=ctx)
    pieces, a = [], 0
    for b in [25, 61, 70, mel.shape[1]]:
        bv.add(mel[:, a:b])
        pieces += bv.pop(final=b == mel.shape[1])
        a = b
    streamed, whole = np.concatenate(pieces), on.generate_at_numpy(mel, 0)
    assert len(streamed) == len(whole)
    assert np.abs(streamed - whole).max() <= 1e-3 * np.abs(whole).max()


def test_the_setting_is_the_tts_artifacts_and_bad_values_are_one_line(tmp_path):
    from text2behaviour.tts.inference import _check_griffinlim

    assert _check_griffinlim({}) == {}
    assert _check_griffinlim({"griffinlim": {"harmonics": True, "n_iter": 48}}) == {"harmonics": True, "n_iter": 48}
    for bad in ({"harmonics": "yes"}, [1], {"n_iter": 0}, {"n_iter": True}, {"n_iter": 2.5}, {"momentum": 0.5}):
        with pytest.raises(ValueError, match="griffinlim"):
            _check_griffinlim({"griffinlim": bad})
    with pytest.raises(InputError, match="harmonics must be true or false"):
        GriffinLimConfig(harmonics=1)
    assert not GriffinLimConfig().harmonics  # a plain vocoder (t2b vocode of a recording) stays exact
    assert issubclass(ArtifactError, Exception)


def test_the_synthesizer_follows_each_voices_setting():
    from pathlib import Path

    from text2behaviour.pipeline.synthesizer import Synthesizer

    models = Path(__file__).resolve().parents[2] / "text2behaviour" / "assets" / "models"
    if not (models / "tts-demo.safetensors").is_file() or not (models / "tts-demo-slt.safetensors").is_file():
        pytest.skip("no shipped TTS voices in this checkout")
    s = Synthesizer.load(need=("tts", "vocoder"))
    assert s.vocoder.config == GriffinLimConfig(**s.tts.griffinlim)
    other = s.for_voice("slt" if s.voice != "slt" else "bdl")
    assert other.vocoder.config == GriffinLimConfig(**other.tts.griffinlim)
    assert other.vocoder.describe()["harmonics"] == other.tts.harmonics
    assert s.tts.griffinlim != other.tts.griffinlim  # (the shipped voices differ: so the swap is tested)
    from text2behaviour.gesture.describe import describe_file, format_description

    for syn in (s, other):
        t = syn.tts
        d = describe_file(t.path)
        assert d["griffinlim_harmonics"] is t.harmonics and d["voice"] == syn.voice
        assert f"griffinlim harmonics: {'on' if t.harmonics else 'off'}" in format_description(d)


def test_harmonic_phase_runs_each_harmonic_on_from_frame_to_frame():
    from text2behaviour.core.harmonics import harmonic_phase

    t, nb = 12, 513
    base = np.random.default_rng(0).uniform(0, 2 * np.pi, (t, nb))
    f0 = np.full(t, 150.0)
    f0[:3] = np.nan  # unvoiced: the random phase kept
    ph = harmonic_phase(base, f0, SPEC)
    np.testing.assert_array_equal(ph[:3], base[:3])
    bin_hz = SR / SPEC.n_fft
    step = 2 * np.pi * 150.0 * SPEC.hop_length / SR
    for k in (1, 4, 10):
        j = int(round(k * 150.0 / bin_hz))
        d = np.angle(np.exp(1j * (ph[4:, j] - ph[3:-1, j])))  # frame-to-frame advance of that bin
        np.testing.assert_allclose(d, np.angle(np.exp(1j * k * step)), atol=1e-9)
        # the Hann window's alternation between a harmonic's neighbouring bins
        assert abs(np.angle(np.exp(1j * (ph[5, j + 1] - ph[5, j] - np.pi)))) < 1e-9


def test_griffin_lim_harmonic_init_numpy_equals_torch_and_leaves_unvoiced_input_as_random():
    import torch

    from text2behaviour.vocoder.griffinlim import GriffinLimVocoder

    wav, _ = _vowel(130.0, seconds=0.8, vibrato=4.0)
    mel = gaussian_smooth(sn.log_mel(wav, SPEC), 1.0, axis=0).astype(np.float32)
    h = GriffinLimVocoder(SPEC, GriffinLimConfig(n_iter=4, harmonics=True, init="harmonic"))
    r = GriffinLimVocoder(SPEC, GriffinLimConfig(n_iter=4, harmonics=True))
    y = h.vocode_numpy(mel)
    yt = h(torch.from_numpy(mel)[None])[0].numpy()
    assert np.abs(y - yt).max() <= 1e-3 * np.abs(yt).max()
    assert np.abs(y - r.vocode_numpy(mel)).max() > 0.05 * np.abs(y).max()
    flat = np.linspace(-2.0, -6.0, 256, dtype=np.float32)[:, None].repeat(30, axis=1)  # a smooth, pitchless spectrum
    assert np.isnan(frame_f0(_mag(flat), SPEC)).all()
    np.testing.assert_array_equal(h.vocode_numpy(flat), r.vocode_numpy(flat))  # nothing voiced: the random init
    with pytest.raises(InputError, match="init must be"):
        GriffinLimConfig(init="phase")
