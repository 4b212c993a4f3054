import numpy as np
import torch

from text2behaviour.pipeline.stream import BlockVocoder
from text2behaviour.vocoder.griffinlim import GriffinLimConfig, GriffinLimVocoder


def _voc():
    return GriffinLimVocoder(config=GriffinLimConfig(n_iter=4))


def _mel(T, seed=0):
    g = np.random.default_rng(seed)
    m = g.normal(-4, 1, (80, T)).astype(np.float32)
    m[:, [q for q in (60, 125) if q < T]] = -11.5  # quiet frames: where the cuts should go
    return m


def _whole(v, mel):
    return v(torch.from_numpy(mel)[None])[0].numpy()


def test_one_block_equals_vocoding_the_whole_mel():
    v = _voc()
    mel = _mel(50)
    bv = BlockVocoder(v, first_frames=40, ctx=4, slack=8)
    bv.add(mel[:, :20])
    assert bv.pop() == []  # not enough for a cut yet, not final
    bv.add(mel[:, 20:])
    out = np.concatenate(bv.pop(final=True))
    assert len(out) == 50 * 256 and np.abs(out - _whole(v, mel)).max() < 1e-6


def test_blocks_cut_at_quiet_frames_gap_free():
    v = _voc()
    mel = _mel(200)
    bv = BlockVocoder(v, first_frames=55, block_frames=60, ctx=4, slack=8)
    bv.add(mel[:, :66])
    assert bv.pop() == []  # a cut in 55..63 needs 63 + ctx frames: 67
    bv.add(mel[:, 66:70])
    (first,) = bv.pop()
    # cut at the quiet frame 60: the first piece is block [0, 64) up to the crossfade (frame 56)
    assert len(first) == 56 * 256 and np.abs(first - _whole(v, mel[:, :64])[: 56 * 256]).max() < 1e-6
    bv.add(mel[:, 70:])
    rest = bv.pop(final=True)
    out = np.concatenate([first, *rest])
    assert len(out) == 200 * 256
    # second cut at the quiet frame 125 (60 + 60 .. + 8): samples between the crossfades come from
    # block [56, 129) alone
    mid = _whole(v, mel[:, 56:129])
    assert np.abs(out[64 * 256 : 121 * 256] - mid[8 * 256 : 65 * 256]).max() < 1e-6
