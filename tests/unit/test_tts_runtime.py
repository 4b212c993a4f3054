"""The numpy DurationTacotron (tts/runtime.py) against the torch module: shipped and tiny random models."""

import numpy as np
import pytest
import torch

from text2behaviour.core.artifacts import save_artifact
from text2behaviour.core.errors import ArtifactError, InputError
from text2behaviour.core.features import MelSpec
from text2behaviour.core.model_lookup import SHIPPED_MODELS
from text2behaviour.tts.configs import DURATION_PRESETS, DurationTacotronConfig
from text2behaviour.tts.inference import TTS
from text2behaviour.tts.model import DurationTacotron
from text2behaviour.tts.runtime import DurationRuntime
from text2behaviour.tts.text.symbols import default_symbols

SHIPPED = SHIPPED_MODELS / "tts-demo.safetensors"
TINY = [dict(DURATION_PRESETS["tiny"]),
        dict(DURATION_PRESETS["tiny"], enc_conv_layers=2, enc_kernel=3, dur_layers=2, dec_kernel=3,
             dec_dilations=[1, 3, 2], postnet_layers=3, postnet_kernel=3),
        dict(DURATION_PRESETS["tiny"], pitch=True, pitch_kernel=3),  # the explicit F0 path
        dict(DURATION_PRESETS["tiny"], pitch=True, pitch_frames=True, pitch_frame_kernel=5)]  # ... and its contour


def _random_model(cfg: DurationTacotronConfig, seed: int) -> DurationTacotron:
    """Every weight random, BatchNorm statistics too (at their defaults a wrong fold would not show)."""
    g = torch.Generator().manual_seed(seed)
    m = DurationTacotron(cfg).eval()
    with torch.no_grad():
        for name, t in m.state_dict().items():
            if not t.is_floating_point():
                continue
            r = torch.rand(t.shape, generator=g)
            t.copy_(0.5 + r if name.endswith(("running_var", "norm.weight")) else (r - 0.5) * 0.6)
    return m


def _torch_infer(model, ids, pace=1.0, t_max=None):
    with torch.no_grad():
        out = model.infer(torch.tensor([ids]), torch.tensor([len(ids)]), pace, t_max=t_max)
    return out["mel_post"][0].numpy(), out["durations"][0].long().numpy()


def _check(model, rt, ids, pace=1.0, tol=2e-5):
    want, d_want = _torch_infer(model, ids, pace)
    got, d = rt.infer(ids, pace)
    assert np.array_equal(d, d_want)
    assert got.shape == want.shape
    err = float(np.abs(got - want).max())
    assert err <= tol * max(1.0, float(np.abs(want).max())), err
    return got, want


@pytest.mark.parametrize("k", range(len(TINY)))
def test_random_tiny_models_match_torch(k):
    cfg = DurationTacotronConfig(n_symbols=20, n_mels=12, **TINY[k])
    model = _random_model(cfg, k)
    rt = DurationRuntime.from_state_dict(model.state_dict(), cfg)
    rng = np.random.default_rng(k)
    for n in (1, 5, 17):
        ids = list(rng.integers(1, 20, n))
        _check(model, rt, ids)
        _check(model, rt, ids, pace=1.7)
    assert rt.receptive_field == model.receptive_field


def test_prefix_decode_matches_torch_before_and_past_the_end():
    cfg = DurationTacotronConfig(n_symbols=20, n_mels=12, **TINY[1])
    model = _random_model(cfg, 5)
    rt = DurationRuntime.from_state_dict(model.state_dict(), cfg)
    ids = list(np.random.default_rng(3).integers(1, 20, 9))
    total = int(rt.infer(ids)[1].sum())
    for t_max in (3, total - 1, total + 7):
        want, _ = _torch_infer(model, ids, t_max=t_max)
        got, _ = rt.infer(ids, t_max=t_max)
        assert got.shape == want.shape == (12, t_max)
        assert np.abs(got - want).max() <= 2e-5 * np.abs(want).max()


def test_minimum_frames_hold_in_both_engines_before_the_pace():
    cfg = DurationTacotronConfig(n_symbols=20, n_mels=12, **TINY[0])
    model = _random_model(cfg, 7)
    rt = DurationRuntime.from_state_dict(model.state_dict(), cfg)
    ids = list(np.random.default_rng(4).integers(1, 20, 8))
    free = rt.infer(ids)[1]
    floor = np.ones(len(ids), np.float32)
    floor[3] = float(free[3]) + 9  # token 3 must last 9 frames longer than it would
    for pace in (1.0, 2.0):
        _, d = rt.infer(ids, pace, min_frames=floor)
        with torch.no_grad():
            out = model.infer(torch.tensor([ids]), torch.tensor([len(ids)]), pace,
                              min_frames=torch.from_numpy(floor)[None])
        assert np.array_equal(d, out["durations"][0].long().numpy())
        assert d[3] == round((free[3] + 9) / pace)  # the floor, then the pace
        others = np.arange(len(ids)) != 3
        assert np.array_equal(d[others], rt.infer(ids, pace)[1][others])


def test_fillers_last_as_long_as_natural_ones_on_the_shipped_model():
    """InferenceConfig.min_token_s: the shipped bdl model predicted um at 0.24-0.28 s (issue 29: um
    0.3-0.7 s, uh 0.2-0.5 s); every filler now lasts its minimum at least, in both engines."""
    for engine in ("numpy", "torch"):
        t = TTS.from_artifact(SHIPPED, engine=engine)
        out = t.synthesize("Um, well, uh, I think so. And then, um, the lights went out.")
        fill = [x for x in out.tokens if x["kind"] == "filler"]
        assert len(fill) == 3
        for x in fill:
            assert x["end"] - x["start"] >= t.inference.min_token_s[x["symbol"]] - 1e-6, (engine, x)
    seq = t.symbols.encode(["[um]", "a"])
    rate = t.melspec.sample_rate / t.melspec.hop_length
    assert t.min_frames(seq).tolist() == [np.ceil(0.32 * rate), 1.0, 1.0]
    assert t.min_frames(t.symbols.encode(["a"])) is None


def test_the_tolerance_catches_a_wrong_bias():
    """A 1e-3 change of one folded conv bias is far outside the tolerance the tests use."""
    cfg = DurationTacotronConfig(n_symbols=20, n_mels=12, **TINY[0])
    model = _random_model(cfg, 1)
    rt = DurationRuntime.from_state_dict(model.state_dict(), cfg)
    rt.dec[0].b = rt.dec[0].b + np.float32(1e-3)
    with pytest.raises(AssertionError):
        _check(model, rt, [3, 4, 5, 6])


@pytest.mark.skipif(not SHIPPED.is_file(), reason="no shipped TTS model")
def test_shipped_model_numpy_engine_matches_torch():
    a = TTS.from_artifact(SHIPPED)
    b = TTS.from_artifact(SHIPPED, engine="torch")
    assert (a.engine, b.engine) == ("numpy", "torch")
    ids = a.symbols.encode(list("hello world, this is a test."))
    _check(b.model, a.model, ids, tol=1e-5)
    text = "Hello, this is a test. Um, well. [breath] Yes."
    oa, ob = a.synthesize(text), b.synthesize(text)
    assert oa.mel.shape == ob.mel.shape and np.abs(oa.mel - ob.mel).max() < 1e-4
    assert [(t["start"], t["end"]) for t in oa.tokens] == [(t["start"], t["end"]) for t in ob.tokens]
    long = "Hello, this is a long sentence with many words in it, so that its prefix is worth decoding."
    fa, fb = a.first_frames(long, 20), b.first_frames(long, 20)
    assert fa.shape == fb.shape == (a.config.n_mels, 20) and np.abs(fa - fb).max() < 1e-4


SYMS = default_symbols()


def _artifact(tmp_path, cfg, state):
    syms = SYMS
    p = tmp_path / "tts.safetensors"
    save_artifact(p, state, "tts", {"arch": "durations", **{k: v for k, v in vars(cfg).items() if k != "arch"}},
                  symbols=syms.symbols, melspec=MelSpec(n_mels=cfg.n_mels).to_dict())
    return p


def test_weights_that_do_not_fit_fail_at_load_with_one_line(tmp_path):
    cfg = DurationTacotronConfig(n_symbols=len(SYMS), n_mels=12, **TINY[0])
    state = DurationTacotron(cfg).state_dict()
    p = _artifact(tmp_path, cfg, state)
    assert TTS.from_artifact(p).engine == "numpy"
    bad = dict(state, **{"dec_out.bias": torch.zeros(5)})
    with pytest.raises(ArtifactError, match=r"tensor dec_out.bias has shape \[5\], the config needs \[12\]"):
        TTS.from_artifact(_artifact(tmp_path, cfg, bad))
    with pytest.raises(ArtifactError, match="missing tensor.*dec_out.bias"):
        TTS.from_artifact(_artifact(tmp_path, cfg, {k: v for k, v in state.items() if k != "dec_out.bias"}))
    with pytest.raises(ArtifactError, match="unexpected tensor.*extra"):
        TTS.from_artifact(_artifact(tmp_path, cfg, dict(state, extra=torch.zeros(2))))
    with pytest.raises(InputError, match="engine must be one of"):
        TTS.from_artifact(p, engine="jax")
    with pytest.raises(InputError, match="numpy TTS engine does not run this model on cuda"):
        TTS.from_artifact(p, device="cuda", engine="numpy")
    q2 = tmp_path / "att.safetensors"  # an attention model: no numpy engine
    save_artifact(q2, {"a": torch.zeros(1)}, "tts", {"arch": "attention"}, symbols=SYMS.symbols,
                  melspec=MelSpec(n_mels=12).to_dict())
    with pytest.raises(InputError, match="numpy TTS engine does not run this model"):
        TTS.from_artifact(q2, engine="numpy")


def test_half_precision_weights_load_as_float32_in_both_engines(tmp_path):
    """`t2b export --half` (core.artifacts.rewrite_artifact(half=True)): the file is about half, the metadata kept,
    both engines read float32 weights equal to the float16 rounding of the originals, and speak
    within the rounding of the full-precision model."""
    from text2behaviour.core.artifacts import load_artifact, read_artifact_metadata, rewrite_artifact

    cfg = DurationTacotronConfig(n_symbols=len(SYMS), n_mels=12, **TINY[2])
    m = _random_model(cfg, 3)
    p = _artifact(tmp_path, cfg, m.state_dict())
    full = p.read_bytes()
    h = tmp_path / "half.safetensors"
    h.write_bytes(full)
    rewrite_artifact(h, half=True)
    assert 0.45 < h.stat().st_size / len(full) < 0.6
    assert read_artifact_metadata(h) == read_artifact_metadata(p)
    for numpy in (True, False):
        a, b = load_artifact(p, numpy=numpy).tensors, load_artifact(h, numpy=numpy).tensors
        for k, v in a.items():
            w = np.asarray(b[k])
            assert w.dtype == np.asarray(v).dtype  # float32 (and the BatchNorm counter's int64) back
            if w.dtype == np.float32:
                assert np.array_equal(w, np.asarray(v).astype(np.float16).astype(np.float32))
    ids = SYMS.encode(list("hello world, this is a test."))
    fa, fb = TTS.from_artifact(p), TTS.from_artifact(h)
    for ta, tb in ((fa, fb), (TTS.from_artifact(p, engine="torch"), TTS.from_artifact(h, engine="torch"))):
        da, db = ta.decode([ids])[0].mel, tb.decode([ids])[0].mel
        assert da.shape == db.shape and 0 < np.abs(da - db).max() < 0.05


def test_export_averages_the_last_checkpoints_of_a_run(tmp_path):
    """`t2b export --average N`: the artifact's weights are the mean of the chosen checkpoint's and
    the N - 1 before it (BatchNorm statistics too; counters the last one's), its steps recorded;
    too few checkpoints, or checkpoints of another model, are one-line errors."""
    import json

    from typer.testing import CliRunner

    from text2behaviour.cli import app
    from text2behaviour.core.artifacts import load_artifact, read_artifact_metadata
    from text2behaviour.core.checkpoints import save_checkpoint

    cfg = DurationTacotronConfig(n_symbols=len(SYMS), n_mels=12, **TINY[0])
    meta = {"config": {"arch": "durations", **{k: v for k, v in vars(cfg).items() if k != "arch"}},
            "symbols": SYMS.symbols, "melspec": MelSpec(n_mels=12).to_dict(), "voice": "v",
            "stats": {"mel_mean": [0.0] * 12, "mel_std": [1.0] * 12}}
    run = tmp_path / "run"
    models = {}
    for step in (100, 200, 300, 400):
        models[step] = _random_model(cfg, step).state_dict()
        save_checkpoint(run / f"ckpt-{step:08d}.pt", {"kind": "tts", "step": step, "meta": json.dumps(meta),
                                                       "modules": {"tacotron": models[step]}})
    cli = CliRunner()
    r = cli.invoke(app, ["export", str(run), "-o", str(tmp_path / "a.safetensors"), "--average", "3"])
    assert r.exit_code == 0, r.output
    w = load_artifact(tmp_path / "a.safetensors", numpy=True).tensors
    for k, v in models[400].items():
        if v.is_floating_point():
            mean = sum(models[s][k].double() for s in (200, 300, 400)).float().numpy() / 3
            assert np.abs(w[k] - mean).max() < 1e-6, k
        else:
            assert np.array_equal(w[k], v.numpy())
    assert read_artifact_metadata(tmp_path / "a.safetensors")["averaged_steps"] == [200, 300, 400]
    assert TTS.from_artifact(tmp_path / "a.safetensors").engine == "numpy"
    r = cli.invoke(app, ["export", str(run / "ckpt-00000200.pt"), "-o", str(tmp_path / "b.safetensors"),
                         "--average", "3"])
    assert r.exit_code == 2 and "needs 2 earlier checkpoints" in r.output and r.output.strip().count("\n") == 0
    other = dict(meta, config={**meta["config"], "dec_channels": cfg.dec_channels * 2})
    save_checkpoint(run / "ckpt-00000500.pt", {"kind": "tts", "step": 500, "meta": json.dumps(other),
                                               "modules": {"tacotron": models[400]}})
    r = cli.invoke(app, ["export", str(run), "-o", str(tmp_path / "c.safetensors"), "--average", "2"])
    assert r.exit_code == 2 and "not of one model" in r.output
    # a checkpoint without mel statistics exports to an artifact that loads (no `stats: null`)
    bare = {k: v for k, v in meta.items() if k != "stats"}
    save_checkpoint(tmp_path / "bare" / "ckpt-00000001.pt", {"kind": "tts", "step": 1, "meta": json.dumps(bare),
                                                             "modules": {"tacotron": models[100]}})
    r = cli.invoke(app, ["export", str(tmp_path / "bare"), "-o", str(tmp_path / "d.safetensors")])
    assert r.exit_code == 0, r.output
    assert "stats" not in read_artifact_metadata(tmp_path / "d.safetensors")
    assert TTS.from_artifact(tmp_path / "d.safetensors").engine == "numpy"
