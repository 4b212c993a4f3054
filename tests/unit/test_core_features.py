import librosa
import numpy as np
import pytest
import torch

from text2behaviour.core.errors import IncompatibleError, InputError
from text2behaviour.core.features import (
    MelSpec,
    frame_times,
    frames_to_seconds,
    hz_to_mel,
    mel_filterbank,
    mel_to_hz,
    num_frames,
    seconds_to_frames,
)

TOL = 1e-3  # max |log-mel difference|; see test_tolerance_is_sharp for what it rejects


def _signal(sr=22050, seconds=1.0, seed=0):
    rng = np.random.default_rng(seed)
    t = np.arange(int(sr * seconds)) / sr
    x = 0.3 * np.sin(2 * np.pi * 220 * t) + 0.2 * np.sin(2 * np.pi * (300 + 2000 * t) * t)
    x += 0.05 * rng.standard_normal(t.shape)
    x[int(0.4 * sr) : int(0.6 * sr)] = 0.0  # silence exercises the log floor
    return x.astype(np.float32)


def _reference(x, window="hann", hop=256, n_fft=1024, floor=1e-5, htk=False, fmax=8000.0):
    """HiFi-GAN-convention log-mel computed with librosa only."""
    pad = (n_fft - hop) // 2
    xp = np.pad(x, (pad, pad), mode="reflect")
    S = np.abs(librosa.stft(xp, n_fft=n_fft, hop_length=hop, win_length=1024, window=window, center=False))
    fb = librosa.filters.mel(sr=22050, n_fft=n_fft, n_mels=80, fmin=0.0, fmax=fmax, htk=htk, norm="slaney")
    return np.log(np.maximum(fb @ S, floor))


def test_mel_matches_librosa_reference():
    x = _signal()
    ours = MelSpec().mel_numpy(x)
    ref = _reference(x)
    assert ours.shape == ref.shape == (80, len(x) // 256)
    assert np.max(np.abs(ours - ref)) < TOL


@pytest.mark.parametrize("sr, n_fft, n_mels, fmin, fmax, htk, norm", [
    (22050, 1024, 80, 0.0, 8000.0, False, "slaney"),  # MelSpec (HiFi-GAN convention)
    (16000, 1024, 27, 0.0, 8000.0, False, "slaney"),  # gesture control features
    (24000, 2048, 100, 30.0, 12000.0, False, "slaney"),
    (22050, 1024, 80, 0.0, 8000.0, True, "slaney"),
    (22050, 512, 40, 50.0, None, False, None),
    (44100, 2048, 128, 0.0, None, True, None),
])
def test_mel_filterbank_equals_librosa(sr, n_fft, n_mels, fmin, fmax, htk, norm):
    ours = mel_filterbank(sr, n_fft, n_mels, fmin, fmax, htk=htk, norm=norm)
    ref = librosa.filters.mel(sr=sr, n_fft=n_fft, n_mels=n_mels, fmin=fmin, fmax=fmax, htk=htk, norm=norm)
    assert ours.dtype == np.float32 and ours.shape == ref.shape == (n_mels, n_fft // 2 + 1)
    np.testing.assert_allclose(ours, ref, rtol=1e-6, atol=1e-9)  # float32 precision, no looser
    assert np.array_equal(ours > 0, ref > 0)  # the same support, band by band


def test_mel_scale_equals_librosa_and_inverts():
    hz = np.array([0.0, 60.0, 999.0, 1000.0, 1001.0, 4000.0, 11025.0])
    for htk in (False, True):
        np.testing.assert_allclose(hz_to_mel(hz, htk), librosa.hz_to_mel(hz, htk=htk), rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(mel_to_hz(hz_to_mel(hz, htk), htk), hz, rtol=1e-12, atol=1e-9)
    assert float(hz_to_mel(1000.0)) == pytest.approx(15.0)  # the linear-log knee of Slaney's scale
    with pytest.raises(InputError, match="norm"):
        mel_filterbank(16000, 512, 20, norm="l2")


@pytest.mark.parametrize(
    "wrong",
    [dict(window="hamming"), dict(hop=200), dict(floor=1e-4), dict(htk=True), dict(fmax=7600.0)],
)
def test_tolerance_is_sharp(wrong):
    """A wrong window, hop, log floor or filter bank is far outside TOL."""
    x = _signal()
    ours = MelSpec().mel_numpy(x)
    ref = _reference(x, **wrong)
    n = min(ours.shape[1], ref.shape[1])
    assert np.max(np.abs(ours[:, :n] - ref[:, :n])) > 50 * TOL


def test_batched_equals_single_and_dtype():
    spec = MelSpec()
    x = torch.from_numpy(np.stack([_signal(seed=0), _signal(seed=1)]))
    batch = spec.mel(x)
    assert batch.shape == (2, 80, x.shape[1] // 256)
    for i in range(2):
        assert torch.allclose(batch[i], spec.mel(x[i]), atol=1e-5)
    assert spec.mel(x.double()).dtype == torch.float64


def test_silence_is_floored_not_minus_inf():
    m = MelSpec().mel_numpy(np.zeros(22050, dtype=np.float32))
    assert np.isfinite(m).all()
    assert np.allclose(m, np.log(1e-5), atol=1e-3)


def test_num_frames_matches_output():
    spec = MelSpec()
    for n in (300, 1000, 22050, 22050 + 17):
        assert spec.mel_numpy(np.zeros(n, np.float32) + 0.1).shape[1] == spec.num_frames(n)


@pytest.mark.parametrize("spec", [MelSpec(), MelSpec(n_fft=1024, win_length=1024, hop_length=512)])
@pytest.mark.parametrize("n", [1, 100, 255, 256, 300, 384, 385, 511, 700])
def test_short_inputs_one_framing_rule(spec, n):
    """Shorter than spec.min_samples: zero-extended at the end to that length, then framed as
    usual; MelSpec.magnitude and core.spectral.stft are one code path, so they agree exactly."""
    from text2behaviour.core.spectral import stft

    x = torch.from_numpy(np.random.default_rng(n).standard_normal((2, n)).astype(np.float32) * 0.1)
    mag = spec.magnitude(x)
    assert mag.shape[-1] == spec.num_frames(n) == max(n // spec.hop_length, 1)
    z = stft(x, spec)
    assert torch.equal(mag, torch.sqrt(z.real.square() + z.imag.square() + 1e-9))
    # the rule itself: the same frames as the explicitly zero-extended signal
    m = spec.min_samples
    ext = torch.nn.functional.pad(x, (0, max(m - n, 0)))
    xp = torch.nn.functional.pad(ext[:, None], (spec.pad, spec.pad), mode="reflect")[:, 0]
    ref = torch.stft(xp, spec.n_fft, spec.hop_length, spec.win_length, torch.hann_window(spec.win_length),
                     center=False, return_complex=True).abs()
    assert torch.allclose(mag, ref, rtol=0, atol=1e-5)


def test_dict_round_trip_and_diff():
    a = MelSpec()
    assert MelSpec.from_dict(a.to_dict()) == a
    b = MelSpec(hop_length=200, n_mels=64)
    d = a.diff(b)
    assert len(d) == 2 and d[0].startswith("hop_length") and d[1].startswith("n_mels")
    with pytest.raises(IncompatibleError, match="hop_length: 256 != 200; n_mels: 80 != 64"):
        a.check_compatible(b, "tts", "vocoder")
    a.check_compatible(MelSpec())
    with pytest.raises(InputError, match="unknown config key 'MelSpec"):
        MelSpec.from_dict({**a.to_dict(), "nfft": 3})


def test_invalid_melspec():
    with pytest.raises(InputError, match="Nyquist"):
        MelSpec(sample_rate=16000, fmax=8001.0)
    with pytest.raises(InputError, match="win_length"):
        MelSpec(win_length=2048)


def test_frame_second_helpers():
    assert MelSpec().fps == pytest.approx(86.1328125)
    assert frames_to_seconds(40, 20) == 2.0
    assert seconds_to_frames(2.02, 20) == 40
    assert list(seconds_to_frames(np.array([0.0, 0.049, 0.051]), 20)) == [0, 1, 1]
    assert num_frames(3.0, 20) == 60 and num_frames(3.03, 20) == 61
    assert np.allclose(frame_times(3, 20), [0.0, 0.05, 0.1])
    with pytest.raises(InputError):
        frames_to_seconds(1, 0)
