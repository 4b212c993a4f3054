"""The mel refiner (tts/refiner.py numpy runtime, tts/refiner_model.py torch module): the two
compute the same refinement, an untrained refiner is the identity, and an output frame depends
only on the frames within steps x reach of it."""

import numpy as np
import pytest
import torch

from text2behaviour.core.errors import ArtifactError
from text2behaviour.tts.refiner import RefinerConfig, RefinerRuntime
from text2behaviour.tts.refiner_model import MelRefiner, refine

CFG = RefinerConfig(n_mels=16, channels=8, blocks=4, steps=3)


def _trained_like(seed=0):
    torch.manual_seed(seed)
    net = MelRefiner(CFG).eval()
    torch.nn.init.normal_(net.outp.weight, std=0.3)  # zero at init (the identity): give it an effect
    torch.nn.init.normal_(net.outp.bias, std=0.1)
    return net


@pytest.mark.parametrize("frames", [1, 9, 57])
@pytest.mark.parametrize("steps", [1, 3])
def test_numpy_runtime_equals_the_torch_module(frames, steps):
    net = _trained_like()
    mel = torch.randn(1, CFG.n_mels, frames, generator=torch.Generator().manual_seed(frames))
    want = refine(net, mel, steps)[0].numpy()
    got = RefinerRuntime.from_state_dict(net.state_dict(), CFG).refine(mel[0].numpy(), steps)
    assert got.shape == (CFG.n_mels, frames) and got.dtype == np.float32
    np.testing.assert_allclose(got, want, atol=2e-5)
    assert np.abs(got - mel[0].numpy()).mean() > 1e-2  # it does change the mel


def test_a_schedule_of_flow_times_is_followed_in_both_engines():
    """times (0, 0.25): x_0.25 = c + 0.25 (x1_hat(c, 0) - c), then the output is x1_hat(x_0.25, 0.25),
    by hand from the module; the numpy runtime equal; a uniform schedule is `steps`' refinement."""
    net = _trained_like(2)
    mel = torch.randn(1, CFG.n_mels, 23, generator=torch.Generator().manual_seed(3))
    m = torch.ones(1, 1, 23)
    with torch.no_grad():
        x = mel + 0.25 * net(mel, mel, torch.zeros(1), m)
        want = (mel + net(x, mel, torch.full((1,), 0.25), m))[0].numpy()
    cfg = RefinerConfig(n_mels=16, channels=8, blocks=4, steps=2, times=(0, 0.25))
    np.testing.assert_allclose(refine(net, mel, times=cfg.schedule)[0].numpy(), want, atol=1e-5)
    got = RefinerRuntime.from_state_dict(net.state_dict(), cfg).refine(mel[0].numpy())
    np.testing.assert_allclose(got, want, atol=2e-5)
    uniform = RefinerRuntime.from_state_dict(net.state_dict(), CFG)
    assert CFG.schedule == (0, 1 / 3, 2 / 3)
    np.testing.assert_allclose(uniform.refine(mel[0].numpy()), refine(net, mel, 3)[0].numpy(), atol=2e-5)
    assert np.abs(got - uniform.refine(mel[0].numpy(), 2)).mean() > 1e-3  # not the uniform 2 steps


def test_a_schedule_must_be_steps_increasing_times_in_0_1():
    for times in [(0.5, 0.25), (0, 1.0), (-0.1, 0.5), (0,)]:
        with pytest.raises(ValueError, match="increasing values"):
            RefinerConfig(steps=2, times=times)
    meta = RefinerConfig(steps=2, times=(0, 0.25)).to_meta()
    assert meta["times"] == [0.0, 0.25] and RefinerConfig.from_meta(meta, "x").schedule == (0.0, 0.25)
    assert "times" not in RefinerConfig().to_meta()
    for bad, msg in [({**meta, "times": "0,0.25"}, "must be a list of numbers"),
                     ({**meta, "times": [0, 0.25, 0.5]}, "2 increasing values")]:
        with pytest.raises(ArtifactError, match=msg):
            RefinerConfig.from_meta(bad, "x")


def test_an_untrained_refiner_is_the_identity():
    rt = RefinerRuntime.from_state_dict(MelRefiner(CFG).state_dict(), CFG)
    mel = np.random.default_rng(0).normal(size=(CFG.n_mels, 30)).astype(np.float32)
    np.testing.assert_allclose(rt.refine(mel), mel, atol=1e-6)


def test_an_output_frame_depends_only_on_the_frames_within_its_reach():
    rt = RefinerRuntime.from_state_dict(_trained_like(1).state_dict(), CFG)
    reach = CFG.steps * CFG.reach
    mel = np.random.default_rng(1).normal(size=(CFG.n_mels, 3 * reach)).astype(np.float32)
    base = rt.refine(mel)
    t = reach  # the frame whose reach ends at frame 2 * reach
    far, near = mel.copy(), mel.copy()
    far[:, t + reach + 1:] += 1.0
    near[:, t + CFG.reach] += 1.0  # within one step's reach (at the very edge: under float32 rounding)
    np.testing.assert_allclose(rt.refine(far)[:, t], base[:, t], atol=1e-6)
    assert np.abs(rt.refine(near)[:, t] - base[:, t]).max() > 1e-6
    # so a chunk refined with `reach` frames of context each side equals the whole mel's refinement there
    np.testing.assert_allclose(rt.refine(mel[:, : t + reach + 1])[:, t], base[:, t], atol=1e-6)


def test_weights_of_another_shape_or_extra_are_refused():
    state = _trained_like().state_dict()
    with pytest.raises(ArtifactError, match="inp.weight has shape"):
        RefinerRuntime.from_state_dict(state, RefinerConfig(n_mels=16, channels=12, blocks=4))
    with pytest.raises(ArtifactError, match="unexpected"):
        RefinerRuntime.from_state_dict({**state, "extra.weight": torch.zeros(2)}, CFG)


# ---- a TTS artifact that carries a refiner (recipes/demo/attach_refiner.py; TTS.from_artifact)

def _tts_with_refiner(tmp_path, steps=2):
    import sys
    from pathlib import Path

    from text2behaviour.core.artifacts import save_artifact
    from text2behaviour.core.features import MelSpec
    from text2behaviour.tts.configs import DURATION_PRESETS, DurationTacotronConfig
    from text2behaviour.tts.model import DurationTacotron
    from text2behaviour.tts.text.symbols import default_symbols

    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "recipes" / "demo"))
    from attach_refiner import attach

    syms = default_symbols()
    torch.manual_seed(0)
    cfg = DurationTacotronConfig(n_symbols=len(syms), n_mels=16, **dict(DURATION_PRESETS["tiny"]))
    base = tmp_path / "tts.safetensors"
    save_artifact(base, DurationTacotron(cfg).state_dict(), "tts",
                  {"arch": "durations", **{k: v for k, v in vars(cfg).items() if k != "arch"}},
                  symbols=syms.symbols, melspec=MelSpec(n_mels=16).to_dict(),
                  stats={"mel_mean": [-5.0] * 16, "mel_std": [2.0] * 16})
    net = _trained_like(3)
    ck = tmp_path / "refiner.pt"
    torch.save({"net": net.state_dict(), "step": 7, "cfg": {"C": CFG.channels, "NB": CFG.blocks, "SIGMA": 0.3}}, ck)
    out = tmp_path / "tts-refined.safetensors"
    attach(base, ck, out, steps=steps)
    return base, out, net


TEXT = "Hello there. [breath] This is the second sentence, and it goes on."


def test_a_tts_artifact_with_a_refiner_refines_every_chunk_alone(tmp_path):
    from text2behaviour.tts.inference import TTS

    base, out, net = _tts_with_refiner(tmp_path)
    plain, refined = TTS.from_artifact(base), TTS.from_artifact(out)
    assert plain.refiner is None and refined.refiner is not None and refined.refiner.cfg.steps == 2
    a, b = plain.synthesize(TEXT), refined.synthesize(TEXT)
    assert a.mel.shape == b.mel.shape and [t["start"] for t in a.tokens] == [t["start"] for t in b.tokens]
    assert np.abs(a.mel - b.mel).mean() > 1e-3  # the refiner acts
    # by hand: each decoded chunk's model-space mel refined alone (the torch module), then denormalised
    utt_chunks = [c for c in plain.stream(TEXT)]
    got = np.concatenate([c.mel for c in refined.stream(TEXT)], axis=1)
    np.testing.assert_allclose(got, b.mel, atol=1e-5)  # streamed chunk by chunk = offline
    assert len(utt_chunks) >= 2
    seqs = [s for s in _chunk_seqs(plain, TEXT)]
    for seq in seqs:
        m, _ = plain.model.infer(seq, 1.0, min_frames=plain.min_frames(seq))
        want = plain.denormalize(refine(net, torch.from_numpy(m)[None], 2)[0].numpy())
        assert any(np.abs(b.mel[:, i:i + want.shape[1]] - want).max() < 1e-4
                   for i in range(b.mel.shape[1] - want.shape[1] + 1))
    # the torch engine refines the same way
    np.testing.assert_allclose(TTS.from_artifact(out, engine="torch").synthesize(TEXT).mel, b.mel, atol=1e-3)
    # a stream's first audio: the first chunk's prefix, decoded and refined alone, equals its start
    long = "This first sentence goes on for a good while so that its start can be decoded alone. Then more."
    full = refined.synthesize(long).mel
    for engine in ("numpy", "torch"):
        tts = refined if engine == "numpy" else TTS.from_artifact(out, engine="torch")
        head = tts.first_frames(long, 5)
        assert head is not None and head.shape == (16, 5)
        np.testing.assert_allclose(head, full[:, :5], atol=1e-3 if engine == "torch" else 1e-5)
    from text2behaviour.tts.decoding import decode_durations_prefix

    _, total = decode_durations_prefix(refined, _chunk_seqs(refined, long)[0], 1)
    need = refined.model.receptive_field + refined.refiner.cfg.steps * refined.refiner.cfg.reach
    assert refined.first_frames(long, total - need) is None  # the refiner's reach counts: nothing saved
    edge = refined.first_frames(long, total - need - 1)
    assert edge is not None
    np.testing.assert_allclose(edge, full[:, : edge.shape[1]], atol=1e-5)  # exact up to the reach's edge


def _chunk_seqs(tts, text):
    from text2behaviour.tts.chunks import plan_chunks

    utt, chunks, _ = plan_chunks(text, tts.frontend, tts.inference, "marked", "marked", 1.0, 0)
    return [tts.symbols.encode([utt.tokens[i].symbol for i in c.tokens]) for c in chunks if c.tokens]


def test_a_broken_refiner_in_an_artifact_is_a_one_line_error(tmp_path):
    from safetensors.torch import load_file

    from text2behaviour.core.artifacts import read_artifact_metadata, save_artifact
    from text2behaviour.tts.inference import TTS

    _, out, _ = _tts_with_refiner(tmp_path)
    meta = read_artifact_metadata(out)
    tensors = load_file(str(out))
    rest = {k: v for k, v in meta.items() if k not in ("kind", "config")}

    def variant(name, tensors=tensors, **changes):
        p = tmp_path / f"{name}.safetensors"
        save_artifact(p, tensors, "tts", meta["config"], **{**rest, **changes})
        return p

    cases = [
        (variant("nometa", refiner=None), "refiner tensors without"),
        (variant("steps", refiner={**rest["refiner"], "steps": 0}), r"refiner.steps' must be a whole number"),
        (variant("field", refiner={**rest["refiner"], "speed": 1}), "unknown field 'speed'"),
        (variant("bands", refiner={**rest["refiner"], "n_mels": 80}), "80 mel bands, the TTS on 16"),
        (variant("shape", refiner={**rest["refiner"], "channels": 6}), "mel refiner weights do not fit"),
        (variant("notensors", tensors={k: v for k, v in tensors.items() if not k.startswith("refiner.")}),
         "without its tensors"),
    ]
    for p, msg in cases:
        with pytest.raises(ArtifactError, match=msg):
            TTS.from_artifact(p)


def test_inspect_shows_the_refiner(tmp_path):
    from text2behaviour.gesture.describe import describe_file, format_description

    base, out, _ = _tts_with_refiner(tmp_path, steps=3)
    d = describe_file(out)
    assert d["refiner"] == {"channels": CFG.channels, "blocks": CFG.blocks, "steps": 3, "times": None}
    assert "mel refiner: 8 channels x 4 blocks, 3 steps\n" in format_description(d) + "\n"
    assert describe_file(base)["refiner"] is None and "mel refiner: none" in format_description(describe_file(base))
    one = format_description({**d, "refiner": {**d["refiner"], "steps": 1, "times": [0.1]}})
    assert "mel refiner: 8 channels x 4 blocks, 1 step at flow times 0.1\n" in one + "\n"


def test_attaching_in_half_precision_rounds_every_float_weight_and_keeps_the_voice(tmp_path):
    """attach(half=True), as the recipe ships the TTS: every float tensor, the TTS's and the
    refiner's, stored as float16 (their float16 rounding exactly), the file about half, and the
    mel within float16's rounding of the float32 artifact's."""
    from safetensors.torch import load_file

    from text2behaviour.tts.inference import TTS

    base, full, _ = _tts_with_refiner(tmp_path)
    half = tmp_path / "half.safetensors"
    import attach_refiner

    attach_refiner.attach(base, tmp_path / "refiner.pt", half, steps=2, half=True)
    a, b = load_file(str(full)), load_file(str(half))
    assert set(a) == set(b)
    floats = [k for k, v in a.items() if v.dtype == torch.float32]
    assert floats and all(b[k].dtype == torch.float16 and torch.equal(b[k], a[k].half()) for k in floats)
    assert all(torch.equal(b[k], a[k]) for k in a if k not in floats)  # integer tensors untouched
    assert half.stat().st_size < 0.6 * full.stat().st_size
    m32, m16 = TTS.from_artifact(full).synthesize(TEXT).mel, TTS.from_artifact(half).synthesize(TEXT).mel
    assert m32.shape == m16.shape
    err = np.abs(m32 - m16).mean()  # 1.8e-4 against a spread of 2.6 on this tiny model
    assert 0 < err < 1e-3 * np.abs(m32 - m32.mean()).mean()
