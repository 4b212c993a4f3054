"""BlockVocoder (pipeline/stream.py): gap-free, seamless blocks that equal vocoding the whole mel."""

import numpy as np
import pytest
import torch

from text2behaviour.core import spectral as S
from text2behaviour.core.features import MelSpec
from text2behaviour.core.spectral import block_context
from text2behaviour.pipeline.stream import BlockVocoder
from text2behaviour.vocoder.griffinlim import GriffinLimConfig, GriffinLimVocoder, frame_phase

HOP = 256


def _speech_mel(seconds=3.5, seed=0):
    """The mel of speech-like audio: harmonics of a gliding pitch under a syllable envelope, with
    a pause, so blocks meet loud and quiet frames alike."""
    sr = 22050
    t = np.arange(int(seconds * sr)) / sr
    f0 = 120 + 30 * np.sin(2 * np.pi * 0.7 * t)
    ph = 2 * np.pi * np.cumsum(f0) / sr
    x = sum(np.sin(k * ph) / k for k in range(1, 12))
    env = np.clip(np.sin(2 * np.pi * 3.1 * t), 0, None) * ((t < 1.6) | (t > 2.1))
    x = 0.3 * env * x + 0.01 * np.random.default_rng(seed).normal(size=t.size)
    return MelSpec().mel_numpy(x.astype(np.float32))


def _stream(bv, mel, steps):
    """Feed the mel in `steps` frame counts; (pieces, their concatenation)."""
    pieces, a = [], 0
    for b in [*steps, mel.shape[1]]:
        bv.add(mel[:, a:b])
        pieces += bv.pop(final=b == mel.shape[1])
        a = b
    return pieces, np.concatenate(pieces)


def test_frame_phase_depends_on_the_frame_only():
    whole = frame_phase(3, 0, 300, 513)
    assert whole.shape == (513, 300) and whole.dtype == np.float32
    assert 0 <= whole.min() and whole.max() < 2 * np.pi
    np.testing.assert_array_equal(frame_phase(3, 50, 170, 513), whole[:, 50:170])
    assert np.abs(frame_phase(4, 0, 300, 513) - whole).mean() > 1.0  # another seed, another phase


def test_griffin_lim_blocks_with_exact_context_equal_the_whole_mel():
    # 4 iterations: block_context = 24 frames is the proven bound, so the cores are exact
    v = GriffinLimVocoder(config=GriffinLimConfig(n_iter=4))
    mel = _speech_mel()
    ctx = block_context(v.melspec, 4)
    bv = BlockVocoder(v, first_frames=60, block_frames=100, ctx=ctx)
    pieces, out = _stream(bv, mel, [50, 83, 90, 200])
    whole = v.generate_at_numpy(mel, 0)  # the block vocoder's engine (numpy)
    # the torch reference: Griffin-Lim on the whole mel from the same per-frame phase
    mag = S.mel_to_linear(torch.from_numpy(mel)[None], v.melspec, v.config.inversion, v.config.nnls_iters,
                          v.config.floor_db)
    phase = torch.from_numpy(frame_phase(v.config.seed, 0, mel.shape[1], mag.shape[1]))[None]
    torch_whole = S._griffin_lim_block(mag, torch.polar(torch.ones_like(mag), phase), v.melspec, 4,
                                       v.config.momentum)[0].numpy()
    assert np.abs(whole - torch_whole).max() <= 2e-5 * np.abs(torch_whole).max()  # 4 iterations: rounding only
    assert len(out) == mel.shape[1] * HOP == len(whole)
    # cuts at 60, then doubling (120) up to 100 frames: 160, 260; each piece ends FADE frames
    # before its cut (the crossfade), the first piece as soon as frame 60 + ctx had arrived
    assert len(pieces[0]) == (60 - BlockVocoder.FADE) * HOP
    assert np.abs(out - whole).max() < 1e-5
    # it holds only the frames later blocks read (the last block, its context, what has not been cut)
    assert bv.kept_frames <= mel.shape[1] - 260 + ctx < mel.shape[1] / 2


def test_griffin_lim_blocks_over_silence_equal_the_whole_mel():
    """Digital silence inside and at the ends of the mel (below the floor: magnitude 0, so the
    numpy engine splits its work there) with blocks cut before, inside and after it: the
    streamed signal is the whole mel's, and silent where the mel is."""
    v = GriffinLimVocoder(config=GriffinLimConfig(n_iter=4))
    mel = _speech_mel()
    quiet = np.float32(np.log(v.melspec.log_floor))
    mel[:, :20] = quiet
    mel[:, 130:170] = quiet
    mel[:, -18:] = quiet
    bv = BlockVocoder(v, first_frames=60, block_frames=100, ctx=block_context(v.melspec, 4))
    _, out = _stream(bv, mel, [50, 140, 165, 260])
    whole = v.generate_at_numpy(mel, 0)
    assert np.abs(out - whole).max() < 1e-5
    assert not whole[: 17 * HOP].any() and not whole[133 * HOP : 167 * HOP].any()
    assert np.abs(whole[60 * HOP : 120 * HOP]).max() > 0.05


def test_default_griffin_lim_streams_without_seams():
    v = GriffinLimVocoder()  # 32 iterations: 32 frames of context reach float noise (stream_context)
    assert v.stream_context == 32 and BlockVocoder(v).ctx == 32
    assert GriffinLimVocoder(config=GriffinLimConfig(n_iter=64)).stream_context == 72
    assert GriffinLimVocoder(config=GriffinLimConfig(n_iter=0)).stream_context == 8  # block_context's bound
    mel = _speech_mel()
    whole = v.generate_at_numpy(mel, 0)
    _, out = _stream(BlockVocoder(v, first_frames=70, block_frames=90), mel, [100, 180])
    cuts = [70, 160, 250]
    err = np.abs(out - whole).max()
    assert len(out) == len(whole) and err < 1e-4
    # no energy dip: the RMS of every frame next to a cut is that of the whole-mel audio
    for c in cuts:
        for f in range(c - 3, c + 3):
            s = slice(f * HOP, (f + 1) * HOP)
            ref = np.sqrt(np.mean(whole[s] ** 2))
            assert abs(np.sqrt(np.mean(out[s] ** 2)) - ref) <= 1e-3 * ref + 1e-6
    # the bound is tight: a short context leaves audible seams
    _, short = _stream(BlockVocoder(v, first_frames=70, block_frames=90, ctx=6), mel, [100, 180])
    assert np.abs(short - whole).max() > 100 * max(err, 1e-6)


class _Local:
    """A position-independent stand-in for a neural vocoder: each frame's samples are its mean level."""

    melspec = MelSpec()

    def __call__(self, mel):
        return torch.repeat_interleave(mel.mean(1), HOP, dim=-1)


def test_a_vocoder_without_generate_at_is_called_per_block():
    mel = _speech_mel(2.0)
    v = _Local()
    pieces, out = _stream(BlockVocoder(v, first_frames=40, block_frames=50, ctx=5, fade=3), mel, [30, 47, 120])
    np.testing.assert_allclose(out, v(torch.from_numpy(mel)[None])[0].numpy(), rtol=0, atol=1e-6)
    assert len(pieces[0]) == 37 * HOP and len(out) == mel.shape[1] * HOP


def test_a_neural_vocoder_streams_equal_to_one_shot():
    from text2behaviour.vocoder.load import HiFiGANVocoder
    from text2behaviour.vocoder.vocos import VocosConfig, VocosGenerator

    torch.manual_seed(0)
    v = HiFiGANVocoder(VocosGenerator(VocosConfig()), MelSpec(), name="vocos")  # untrained: the same receptive field
    mel = _speech_mel(2.5)
    _, out = _stream(BlockVocoder(v, first_frames=70, block_frames=90), mel, [100, 180])
    whole = v(torch.from_numpy(mel)[None])[0].numpy()
    assert len(out) == len(whole) and np.abs(out - whole).max() < 1e-5  # peak 0.06


def test_short_mels_and_bad_settings():
    v = GriffinLimVocoder(config=GriffinLimConfig(n_iter=2))
    mel = _speech_mel(0.3)
    bv = BlockVocoder(v, first_frames=60)
    bv.add(mel)
    assert list(bv.pop()) == []  # not enough for the first cut yet, not final
    (only,) = bv.pop(final=True)
    np.testing.assert_allclose(only, v.generate_at_numpy(mel, 0), rtol=0, atol=1e-6)
    with pytest.raises(Exception, match="fade"):
        BlockVocoder(v, first_frames=4, fade=2)
