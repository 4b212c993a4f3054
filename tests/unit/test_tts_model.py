import numpy as np
import pytest
import torch

from text2behaviour.core.features import MelSpec
from text2behaviour.tts.chunks import split_chunks
from text2behaviour.tts.configs import InferenceConfig
from text2behaviour.tts.inference import TTS
from text2behaviour.tts.join import token_spans
from text2behaviour.tts.layers import beta_binomial, guided_attention_weights
from text2behaviour.tts.model import Tacotron, TacotronConfig
from text2behaviour.tts.text.frontend import analyze
from text2behaviour.tts.text.symbols import default_symbols

SYMS = default_symbols()


def _tiny(**kw):
    torch.manual_seed(0)
    cfg = TacotronConfig.preset("tiny", n_symbols=len(SYMS), **kw)
    return Tacotron(cfg).eval(), cfg


@pytest.mark.parametrize("attention", ["location", "dca"])
@pytest.mark.parametrize("r", [1, 2, 3])
def test_teacher_forced_shapes_and_masking(attention, r):
    model, cfg = _tiny(attention=attention, r=r)
    lens = torch.tensor([9, 5, 3])
    ids = torch.randint(3, len(SYMS), (3, 9))
    t = 4 * r
    out = model(ids, lens, torch.randn(3, 80, t))
    assert out["mel"].shape == out["mel_post"].shape == (3, 80, t)
    assert out["gate"].shape == (3, t // r)
    a = out["alignment"]
    assert a.shape == (3, t // r, 9)
    assert torch.allclose(a.sum(-1), torch.ones(3, t // r), atol=1e-5)
    assert a[1, :, 5:].abs().max() < 1e-6 and a[2, :, 3:].abs().max() < 1e-6
    with pytest.raises(ValueError, match="multiple of r"):
        if r > 1:
            model(ids, lens, torch.randn(3, 80, t + 1))
        else:
            raise ValueError("multiple of r")


def test_self_feed_reads_own_frames_only():
    """self_feed=0 is plain teacher forcing; self_feed=1 ignores the ground-truth frames after
    the first step (scheduled sampling), so changing them changes nothing."""
    model, cfg = _tiny(r=2)
    lens = torch.tensor([7, 4])
    ids = torch.randint(3, len(SYMS), (2, 7))
    mels = torch.randn(2, 80, 12)
    other = mels.clone()
    other[:, :, 1:] = torch.randn(2, 80, 11)  # the first decoder input (zeros) is unchanged
    tf = model(ids, lens, mels)["mel"]
    assert torch.equal(tf, model(ids, lens, mels, self_feed=0.0)["mel"])
    assert not torch.allclose(tf, model(ids, lens, other)["mel"])
    assert torch.allclose(model(ids, lens, mels, self_feed=1.0)["mel"], model(ids, lens, other, self_feed=1.0)["mel"])


def test_teacher_schedule_ramps_and_validates():
    from text2behaviour.core.errors import ConfigError
    from text2behaviour.tts.train import TeacherConfig

    t = TeacherConfig(self_feed=0.5, start_step=100, ramp_steps=100)
    assert t.at(0) == 0.0 and t.at(99) == 0.0
    assert 0.0 < t.at(120) < t.at(150) < 0.5
    assert t.at(199) == t.at(5000) == 0.5
    with pytest.raises(ConfigError, match="self_feed"):
        TeacherConfig(self_feed=1.5)


def test_presets_sizes():
    n = {p: Tacotron(TacotronConfig.preset(p, n_symbols=len(SYMS))).num_parameters() for p in ("tiny", "small")}
    assert n["tiny"] < 300_000
    assert n["small"] <= 5_000_000
    assert TacotronConfig.preset("small").r in (2, 3)


def test_beta_binomial_prior_and_guided_weights():
    p = beta_binomial(11, 0.1, 0.9)
    assert p.sum().item() == pytest.approx(1.0, abs=1e-5)
    assert p[0] == p.max()  # mostly stay, sometimes move forward
    w = guided_attention_weights(torch.tensor([10]), torch.tensor([20]), 12, 25, 0.2)
    assert w.shape == (1, 25, 12)
    assert w[0, 0, 0] == 0 and w[0, 19, 0] > 0.9 and w[0, 20:].abs().max() == 0 and w[0, :, 10:].abs().max() == 0


def test_guided_weights_follow_given_positions():
    pos = torch.tensor([[0.05, 0.6, 0.7, 0.95]])  # token 0 is short, then a long gap before token 1
    w = guided_attention_weights(torch.tensor([4]), torch.tensor([20]), 4, 20, 0.1, pos)
    diag = guided_attention_weights(torch.tensor([4]), torch.tensor([20]), 4, 20, 0.1)
    assert w[0, 12, 1] < 0.01 and diag[0, 12, 1] > 0.5  # step 12 of 20 sits at token 1 only under the prior
    assert w[0, 1, 0] < 0.01 and w[0, 19, 3] < 0.02 and w[0, 19, 0] > 0.99


def test_expected_durations_recover_class_durations():
    from text2behaviour.tts.data import duration_class, expected_durations

    rng = np.random.default_rng(0)
    true = {"phone": 6.0, "[breath]": 40.0, "[um]": 90.0, " ": 2.0, ".": 25.0, "<end>": 10.0}
    toks, frames = [], []
    for _ in range(200):
        t = ["[breath]"] * int(rng.integers(0, 2)) + ["a", "b"] * int(rng.integers(2, 9)) \
            + [" "] * int(rng.integers(1, 6)) + ["[um]"] * int(rng.integers(0, 3)) \
            + ["c", "."] * int(rng.integers(1, 4))
        toks.append(t)
        frames.append(sum(true[duration_class(x)] for x in [*t, "<end>"]) + rng.normal(0, 1))
    d = expected_durations(toks, frames)
    for k, v in true.items():
        assert d[k] == pytest.approx(v, abs=1.5), (k, d)


def test_token_spans_monotone():
    a = np.zeros((6, 4))
    for s, j in enumerate([0, 0, 1, 3, 2, 3]):  # backwards glitch at step 4, skip of token 2
        a[s, j] = 1
    st, en = token_spans(a, 4)
    assert st.tolist() == [0, 2, 3, 3] and en.tolist() == [2, 3, 3, 6]


def test_chunking_covers_every_token_in_order():
    cfg = InferenceConfig(max_chunk_tokens=40, min_chunk_tokens=5)
    utt = analyze("One two three four five six seven, eight nine ten eleven twelve thirteen. "
                  "[pause=0.4] Hello [breath] again and again and again and again, friends! Bye.")
    chunks = split_chunks(utt.tokens, cfg)
    seen = [i for c in chunks for i in c.tokens]
    assert seen == sorted(seen) and len(set(seen)) == len(seen)
    spoken = {i for i, t in enumerate(utt.tokens) if t.kind not in ("space", "pause")}
    assert spoken <= set(seen)
    assert all(len(c.tokens) <= 40 for c in chunks)
    pauses = [c.pause_after_s for c in chunks]
    assert 0.4 in pauses and cfg.sentence_pause_s in pauses
    for c in chunks:
        if c.tokens:
            assert utt.tokens[c.tokens[0]].kind != "space" and utt.tokens[c.tokens[-1]].kind != "space"


def test_untrained_inference_outputs_are_consistent():
    model, cfg = _tiny()
    tts = TTS.from_model(model, cfg, SYMS, MelSpec())
    out = tts.synthesize("Hello there [breath] um, how are you? [pause=0.5] Fine.")
    assert out.mel.dtype == np.float32 and out.mel.shape[0] == 80
    assert out.alignment.shape == (out.mel.shape[1], len(out.tokens))
    assert out.duration_s == pytest.approx(out.mel.shape[1] / MelSpec().fps)
    starts = [t["start"] for t in out.tokens]
    assert starts == sorted(starts)
    assert all(0 <= t["start"] <= t["end"] <= out.duration_s + 1e-9 for t in out.tokens)
    pause = next(t for t in out.tokens if t["kind"] == "pause")
    assert pause["end"] - pause["start"] == pytest.approx(0.5, abs=1.5 / MelSpec().fps)
    assert [w["text"] for w in out.words] == ["Hello", "there", "um", "how", "are", "you", "Fine"]
    again = tts.synthesize("Hello there [breath] um, how are you? [pause=0.5] Fine.")
    assert np.array_equal(out.mel, again.mel)  # seeded
    fast = tts.synthesize("Hello there [breath] um, how are you? [pause=0.5] Fine.", pace=2.0)
    assert fast.mel.shape[1] == round(out.mel.shape[1] / 2)
    assert fast.tokens[-1]["end"] == pytest.approx(out.tokens[-1]["end"] / 2, abs=1e-6)
    with pytest.raises(Exception, match="pace"):
        tts.synthesize("hi", pace=0)


def test_long_paragraph_terminates_within_cap():
    model, cfg = _tiny()
    inf = InferenceConfig(batch_size=16)
    tts = TTS.from_model(model, cfg, SYMS, MelSpec(), inference=inf)
    sentence = "The quick brown fox, who was rather tired, jumped over the lazy dog near the river bank. "
    text = (sentence * 30)[:2000]
    utt = analyze(text)
    out = tts.synthesize(text)
    assert len(out.chunks) >= 20
    assert all(c["tokens"] <= inf.max_chunk_tokens for c in out.chunks)
    # every chunk ends at the latest at its cap
    for c in out.chunks:
        cap = int(np.ceil((inf.max_frames_per_token * (c["tokens"] + 1) + inf.cap_margin_frames) / cfg.r)) * cfg.r
        assert c["frames"] <= cap
    assert len(out.tokens) == len(utt.tokens)
    assert sum(c["tokens"] for c in out.chunks) >= sum(t.kind not in ("space",) for t in utt.tokens)
    assert out.alignment.shape[1] == len(utt.tokens)


def test_encoder_output_does_not_depend_on_batch_padding():
    torch.manual_seed(0)
    cfg = TacotronConfig.preset("tiny", n_symbols=len(SYMS), enc_conv_layers=3)
    model = Tacotron(cfg).eval()
    ids = torch.randint(3, len(SYMS), (2, 9))
    ids[1, 4:] = 0
    with torch.no_grad():
        both = model.encode(ids, torch.tensor([9, 4]))
        alone = model.encode(ids[1:, :4], torch.tensor([4]))
    assert torch.allclose(both[1, :4], alone[0], atol=1e-6)
