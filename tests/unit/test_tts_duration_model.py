"""Invariants of the non-attentive (durations) acoustic model and its layers."""

import itertools

import numpy as np
import pytest
import torch

from text2behaviour.core.features import MelSpec
from text2behaviour.tts.inference import TTS
from text2behaviour.tts.layers import AlignmentLearner, expand_by_durations, monotonic_alignment
from text2behaviour.tts.losses import LossConfig, alignment_log_prior, anchor_log_prior, duration_model_loss
from text2behaviour.tts.model import DurationTacotron, DurationTacotronConfig
from text2behaviour.tts.text.symbols import default_symbols

SYMS = default_symbols()


def _tiny(**kw):
    torch.manual_seed(0)
    cfg = DurationTacotronConfig.preset("tiny", n_symbols=len(SYMS), **kw)
    return DurationTacotron(cfg).eval(), cfg


def _best_path_score(lp: np.ndarray) -> float:
    """Exhaustive search over monotonic paths (each of the N tokens >= 1 frame, in order)."""
    t, n = lp.shape
    best = -np.inf
    for cuts in itertools.combinations(range(1, t), n - 1):
        bounds = (0, *cuts, t)
        score = sum(lp[bounds[j]:bounds[j + 1], j].sum() for j in range(n))
        best = max(best, score)
    return best


@pytest.mark.parametrize("t,n", [(5, 1), (6, 3), (8, 4), (7, 7)])
def test_monotonic_alignment_is_the_best_monotonic_path(t, n):
    g = torch.Generator().manual_seed(t * 10 + n)
    lp = torch.randn(3, t + 2, n + 1, generator=g).log_softmax(-1)  # padded batch
    t_lens, n_lens = torch.tensor([t, t, t]), torch.tensor([n, n, n])
    hard = monotonic_alignment(lp, t_lens, n_lens)
    for k in range(3):
        h = hard[k].numpy()
        assert (h[t:] == 0).all() and (h[:, n:] == 0).all()  # nothing outside the item
        assert (h[:t].sum(1) == 1).all()  # one token per frame
        path = h[:t].argmax(1)
        assert path[0] == 0 and path[-1] == n - 1 and (np.diff(path) >= 0).all() and (np.diff(path) <= 1).all()
        score = float((lp[k, :t, :n].numpy() * h[:t, :n]).sum())
        assert score == pytest.approx(_best_path_score(lp[k, :t, :n].numpy()), abs=1e-4)


def test_expand_by_durations_repeats_tokens_and_marks_positions():
    mem = torch.arange(6, dtype=torch.float32).view(1, 3, 2).repeat(2, 1, 1)
    d = torch.tensor([[2, 1, 3], [1, 0, 1]])
    out, pos, valid = expand_by_durations(mem, d)
    assert out.shape == (2, 6, 2) and pos.shape == (2, 6, 2)
    assert out[0, :, 0].tolist() == [0, 0, 2, 4, 4, 4]
    assert out[1, :, 0].tolist() == [0, 4, 0, 0, 0, 0] and valid[1].tolist() == [True, True] + [False] * 4
    assert pos[0, :, 0].tolist() == pytest.approx([0.25, 0.75, 0.5, 1 / 6, 0.5, 5 / 6])
    assert pos[0, 3, 1] == pytest.approx(np.log(4)) and (pos[1, 2:] == 0).all()


def test_forward_durations_follow_the_alignment_and_losses_backpropagate():
    model, cfg = _tiny()
    model.train()
    ids = torch.randint(1, len(SYMS), (2, 7))
    ids[1, 5:] = 0
    lens, mel_lens = torch.tensor([7, 5]), torch.tensor([20, 12])
    mels = torch.randn(2, 80, 20)
    pos = torch.linspace(0, 1, 7).repeat(2, 1)
    prior = alignment_log_prior(pos, mel_lens, 20, 0.1)
    out = model(ids, lens, mels, mel_lens, log_prior=prior)
    assert out["mel"].shape == out["mel_post"].shape == (2, 80, 20)
    assert out["durations"].sum(1).tolist() == [20, 12]
    d = out["durations"]
    assert (d[0] >= 1).all() and (d[1, :5] >= 1).all() and (d[1, 5:] == 0).all()
    batch = {"mels": mels, "mel_lens": mel_lens, "token_lens": lens}
    losses = duration_model_loss(out, batch, LossConfig(align_bin_start=0), step=0)
    assert all(torch.isfinite(v) for v in losses.values())
    losses["loss"].backward()
    for name in ("aligner.key.0.weight", "aligner.query.0.weight", "duration_out.weight", "dec_in.weight",
                 "encoder.embed.weight", "postnet.0.conv.weight"):
        grad = dict(model.named_parameters())[name].grad
        assert grad is not None and grad.abs().sum() > 0, name


def test_aligner_prior_moves_the_hard_alignment():
    torch.manual_seed(0)
    al = AlignmentLearner(80, 16, 8)
    mels, text = torch.randn(1, 80, 30), torch.randn(1, 3, 16)
    mask = torch.ones(1, 3, dtype=torch.bool)
    for centres in ([0.1, 0.2, 0.6], [0.3, 0.8, 0.95]):
        prior = alignment_log_prior(torch.tensor([centres]), torch.tensor([30]), 30, 0.05)
        d = monotonic_alignment(al(mels, text, mask, prior * 100), torch.tensor([30]), torch.tensor([3])).sum(1)[0]
        # a strong prior puts each boundary midway between neighbouring centres
        cuts = 30 * (np.array(centres[:-1]) + np.array(centres[1:])) / 2
        expect = np.diff(np.concatenate([[0], cuts, [30]]))
        assert d.tolist() == pytest.approx(expect.tolist(), abs=1)


def test_anchors_hold_annotated_tokens_to_their_frames_and_leave_the_rest_to_the_aligner():
    """Random aligner scores; token 2 anchored to frames 12..19 of item 0 (item 1 has no anchor):
    the hard alignment gives token 2 exactly those frames, and item 1 is as without anchors."""
    torch.manual_seed(1)
    logp = torch.randn(2, 30, 5) * 3
    lens, toks = torch.tensor([30, 30]), torch.tensor([5, 5])
    free = monotonic_alignment(logp, lens, toks)
    prior = anchor_log_prior([[(2, 12, 20)], []], 30, 5, penalty=50.0)
    hard = monotonic_alignment(logp + prior, lens, toks)
    frames = hard[0, :, 2].nonzero().flatten().tolist()
    assert frames == list(range(12, 20))
    assert free[0, :, 2].nonzero().flatten().tolist() != frames  # the scores alone put it elsewhere
    assert torch.equal(hard[1], free[1])
    # inside the span only token 2 is free of the penalty; outside it only token 2 carries it
    assert prior[0, 15].tolist() == [-50.0, -50.0, 0.0, -50.0, -50.0] and prior[0, 5].tolist() == [0, 0, -50, 0, 0]
    # an anchored first token (a breath that opens the utterance) also owns the lead-in before it
    lead = anchor_log_prior([[(0, 4, 9)]], 30, 5, penalty=50.0)
    assert (lead[0, :9, 0] == 0).all() and (lead[0, 9:, 0] == -50).all() and (lead[0, :9, 1:] == -50).all()
    d = monotonic_alignment(logp[:1] + lead, lens[:1], toks[:1])[0, :, 0].nonzero().flatten().tolist()
    assert d == list(range(9))


def test_batched_inference_equals_single_items_and_every_token_is_spoken():
    model, cfg = _tiny(enc_conv_layers=2, dur_layers=2)  # stacked convs: padding must not leak in
    tts = TTS.from_model(model, cfg, SYMS, MelSpec())
    seqs = [SYMS.encode(list("hɛloʊ")) + [SYMS.end_id], SYMS.encode(list("ab")) + [SYMS.end_id]]
    both = tts.decode(seqs)
    for s, b in zip(seqs, both, strict=True):
        one = tts.decode([s])[0]
        assert np.allclose(one.mel, b.mel, atol=1e-5)
        assert b.alignment.shape == (b.mel.shape[1], len(s))
        assert (b.alignment.sum(0) >= 1).all() and b.coverage == 1.0 and b.stopped and b.finished


def test_pace_scales_durations_and_timings():
    model, cfg = _tiny()
    tts = TTS.from_model(model, cfg, SYMS, MelSpec())
    text = "Hello there [breath] um, how are you? [pause=0.5] Fine."
    out = tts.synthesize(text)
    assert out.finished and out.alignment.shape == (out.mel.shape[1], len(out.tokens))
    starts = [t["start"] for t in out.tokens]
    assert starts == sorted(starts)
    pause = next(t for t in out.tokens if t["kind"] == "pause")
    assert pause["end"] - pause["start"] == pytest.approx(0.5, abs=1.5 / MelSpec().fps)
    slow = tts.synthesize(text, pace=0.5)
    speech = out.mel.shape[1] - round(0.5 * MelSpec().fps) - round(0.25 * MelSpec().fps)
    assert slow.mel.shape[1] > out.mel.shape[1] + 0.8 * speech  # speech twice as long, pauses kept


def test_config_validates():
    with pytest.raises(ValueError, match="dec_dilations"):
        DurationTacotronConfig(dec_dilations=[])
    with pytest.raises(ValueError, match="arch"):
        DurationTacotronConfig(arch="attention")
    with pytest.raises(ValueError, match="pitch_kernel must be an odd"):
        DurationTacotronConfig(pitch=True, pitch_kernel=4)  # an even kernel would lengthen the token axis
    assert DurationTacotronConfig().r == 1


def test_first_frames_are_the_start_of_the_streamed_first_chunk():
    model, cfg = _tiny()
    tts = TTS.from_model(model, cfg, SYMS, MelSpec())
    text = "Hello there, how are you today, my good friend? [breath] Fine, thanks."
    first = next(tts.stream(text, pace=0.5, seed=2)).mel
    rf = model.receptive_field
    assert rf == 2 * (1 + 2) + 2 * 2  # the tiny preset: dilations 1, 2 (kernel 5), 2 postnet layers (kernel 5)
    speech = first.shape[1] - round(0.25 * MelSpec().fps)  # the chunk's mel ends with the sentence pause
    n = speech - rf - 3
    head = tts.first_frames(text, n, pace=0.5, seed=2)
    assert head.shape == (cfg.n_mels, n)
    np.testing.assert_allclose(head, first[:, :n], rtol=0, atol=1e-5)
    # a prefix that needs (nearly) the whole chunk saves nothing
    assert tts.first_frames(text, speech - rf, pace=0.5, seed=2) is None
    assert tts.first_frames("[pause=0.5] Hi.", 5) is None  # the first chunk is a silence
