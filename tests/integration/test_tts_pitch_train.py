"""The explicit F0 path (model.pitch) in training: the decoder uses each token's pitch, the
predictor is trained beside it, the numpy engine speaks it, and a trained model without the path
warm-starts one with it (train.init_from)."""

import dataclasses
import json
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

sys.path.insert(0, str(Path(__file__).parent))
from tts_synthetic import MANY, pitched_items, write_pitched, write_synthetic  # noqa: E402

from text2behaviour.core.checkpoints import load_checkpoint  # noqa: E402
from text2behaviour.core.errors import ConfigError, InputError  # noqa: E402
from text2behaviour.tts.configs import DurationTacotronConfig  # noqa: E402
from text2behaviour.tts.data import TTSDataset  # noqa: E402
from text2behaviour.tts.inference import TTS  # noqa: E402
from text2behaviour.tts.model import DurationTacotron  # noqa: E402
from text2behaviour.tts.train import export_checkpoint, train  # noqa: E402

ARGS = ["arch='durations'", "preset='tiny'", "train.batch_size=8", "train.lr=5e-3", "train.log_every=10",
        "data.eval_items=1", "data.griffin_lim_iters=0", "loss.align_bin_start=100"]
STEPS = 250


def _run(data, run, extra=()):
    res = train(None, data, run, ARGS + [f"train.max_steps={STEPS}", f"train.eval_every={STEPS}",
                                        f"train.ckpt_every={STEPS}", *extra], progress=False)
    assert res.status == "finished"
    lines = [json.loads(x) for x in (Path(run) / "metrics.jsonl").read_text().splitlines()]
    return res, [x for x in lines if "mel_post" in x]


def test_the_decoder_uses_the_pitch_it_is_given(tmp_path):
    """Each token's spectrum moves with a random pitch the text cannot tell (every sentence four
    times, each with its own pitch): with the pitch path the mel loss falls well below the same
    model's without it, and at inference raising a token's pitch moves its frames along that
    spectral direction."""
    direction = write_pitched(tmp_path / "data", MANY[:4] * 4)
    _, plain = _run(tmp_path / "data", tmp_path / "plain")
    res, pitched = _run(tmp_path / "data", tmp_path / "pitched", ["model.pitch=true"])
    tail = lambda rows, k: float(np.mean([x[k] for x in rows[-5:]]))  # noqa: E731
    with_pitch, without = tail(pitched, "mel_post"), tail(plain, "mel_post")
    assert with_pitch < 0.8 * without, (with_pitch, without)
    assert "pitch" in pitched[-1] and "pitch" not in plain[-1] and np.isfinite(tail(pitched, "pitch"))

    tts = TTS.from_artifact(export_checkpoint(load_checkpoint(res.checkpoint), tmp_path / "tts.safetensors"),
                            engine="torch")
    model, ds = tts.model, TTSDataset(tmp_path / "data")
    ids = torch.tensor([ds.ids[0]])
    lens = torch.tensor([len(ds.ids[0])])
    mask = torch.ones(1, len(ds.ids[0]), dtype=torch.bool)
    with torch.no_grad():
        memory = model.encode(ids, lens)
        d = torch.expm1(model.log_durations(memory, mask)).clamp_min(1).round()
        mels = [model.postnet_residual(*model.decode(model.add_pitch(memory, torch.full(ids.shape, v), mask), d)[:2])
                for v in (-1.0, 1.0)]
    # model-space (normalised) mel: the direction, per band, in units of the band's spread
    dirn = torch.from_numpy(direction / ds.std[:, 0])
    shift = ((mels[1] - mels[0])[0] * dirn[:, None]).sum(0) / dirn.norm() ** 2  # per frame
    n_voiced = int(d[0, :-1].sum())
    assert float(shift[:n_voiced].mean()) > 0.5, float(shift[:n_voiced].mean())


def test_the_decoder_uses_the_contour_within_tokens(tmp_path):
    """The spectrum follows a pitch that also glides within each token: with the contour path
    (model.pitch_frames) the mel loss falls well below the per-token pitch path's, its frame
    predictor is trained beside it, and the numpy engine speaks the model as torch does."""
    write_pitched(tmp_path / "data", MANY[:4] * 4, glide=1.0)
    _, token = _run(tmp_path / "data", tmp_path / "token", ["model.pitch=true"])
    res, frames = _run(tmp_path / "data", tmp_path / "frames", ["model.pitch=true", "model.pitch_frames=true"])
    tail = lambda rows, k: float(np.mean([x[k] for x in rows[-5:]]))  # noqa: E731
    with_contour, without = tail(frames, "mel_post"), tail(token, "mel_post")
    assert with_contour < 0.8 * without, (with_contour, without)
    assert "pitch_frames" not in token[-1] and np.isfinite(tail(frames, "pitch_frames"))
    art = export_checkpoint(load_checkpoint(res.checkpoint), tmp_path / "tts.safetensors")
    a, b = TTS.from_artifact(art, engine="torch"), TTS.from_artifact(art)
    assert getattr(b.model, "numpy", False)
    x, y = a.synthesize(MANY[0]).mel, b.synthesize(MANY[0]).mel
    assert x.shape == y.shape and float(np.abs(x - y).max()) < 1e-3


def test_contour_path_needs_the_pitch_path():
    with pytest.raises(ValueError, match="pitch_frames needs model.pitch"):
        DurationTacotronConfig(pitch_frames=True)


def test_numpy_engine_speaks_the_pitch_model_as_torch_does(tmp_path):
    write_pitched(tmp_path / "data", MANY[:4])
    res = train(None, tmp_path / "data", tmp_path / "run", ARGS + ["model.pitch=true", "train.max_steps=5",
                "train.eval_every=100", "train.ckpt_every=5"], progress=False)
    art = export_checkpoint(load_checkpoint(res.checkpoint), tmp_path / "tts.safetensors")
    a, b = TTS.from_artifact(art, engine="torch"), TTS.from_artifact(art)
    assert getattr(b.model, "numpy", False)
    x, y = a.synthesize(MANY[0]).mel, b.synthesize(MANY[0]).mel
    assert x.shape == y.shape and float(np.abs(x - y).max()) < 1e-3


def test_init_from_warm_starts_the_pitch_path_from_a_model_without_it(tmp_path):
    write_pitched(tmp_path / "data", MANY[:4])
    base = train(None, tmp_path / "data", tmp_path / "base", ARGS + ["train.max_steps=5", "train.eval_every=100",
                 "train.ckpt_every=5"], progress=False)
    from text2behaviour.tts.train import _load_init, load_train_config

    cfg = load_train_config(None, ARGS + ["model.pitch=true"])
    ds = TTSDataset(tmp_path / "data")
    mcfg = cfg.model_config(len(ds.symbols), ds.melspec.n_mels)
    model = DurationTacotron(mcfg).eval()
    _load_init(model, str(base.checkpoint))
    old = DurationTacotron(dataclasses.replace(mcfg, pitch=False)).eval()
    old.load_state_dict(load_checkpoint(base.checkpoint)["modules"]["tacotron"])
    ids, lens = torch.tensor([ds.ids[0]]), torch.tensor([len(ds.ids[0])])
    # the added path starts at zero: the warm-started model speaks as the one it came from
    assert torch.allclose(model.infer(ids, lens)["mel_post"], old.infer(ids, lens)["mel_post"], atol=1e-6)
    res = train(None, tmp_path / "data", tmp_path / "warm", ARGS + ["model.pitch=true", "train.max_steps=3",
                f"init_from='{base.checkpoint}'", "train.eval_every=100", "train.ckpt_every=3"], progress=False)
    w = load_checkpoint(res.checkpoint)["modules"]["tacotron"]
    b0 = load_checkpoint(base.checkpoint)["modules"]["tacotron"]
    # started from the base weights: after 3 small steps the encoder is still near them, far from a fresh init
    fresh = train(None, tmp_path / "data", tmp_path / "fresh", ARGS + ["model.pitch=true", "train.max_steps=3",
                  "train.eval_every=100", "train.ckpt_every=3", "train.seed=99"], progress=False)
    f = load_checkpoint(fresh.checkpoint)["modules"]["tacotron"]
    k = "encoder.embed.weight"
    assert (w[k] - b0[k]).norm() < 0.5 * (f[k] - b0[k]).norm()
    with pytest.raises(ConfigError, match="init_from: .*not found"):
        train(None, tmp_path / "data", tmp_path / "x", ARGS + ["init_from='nope.pt'", "train.max_steps=1"],
              progress=False)


def test_pitch_model_on_data_without_pitch_is_one_clear_error(tmp_path):
    write_synthetic(tmp_path / "data", MANY[:4])
    with pytest.raises(InputError, match="model.pitch needs each utterance's pitch"):
        train(None, tmp_path / "data", tmp_path / "run", ARGS + ["model.pitch=true", "train.max_steps=1"],
              progress=False)


def test_pitched_items_voice_every_token_but_the_end():
    items, _ = pitched_items(MANY[:2])
    for it in items:
        assert np.isnan(it["pitch"][-2:]).all() and np.isfinite(it["pitch"][:-2]).all()


def test_init_from_an_exported_artifact_starts_from_its_weights(tmp_path):
    """init_from may name a TTS artifact (another voice's shipped model, float16 included): the
    model starts with its tensors as float32, and an artifact of another symbol table or mel
    analysis is one clear error."""
    from types import SimpleNamespace

    from text2behaviour.pipeline.registry import export_checkpoint as export
    from text2behaviour.tts.text.symbols import SymbolTable
    from text2behaviour.tts.train import _load_init, load_train_config

    write_pitched(tmp_path / "data", MANY[:4])
    base = train(None, tmp_path / "data", tmp_path / "base", ARGS + ["model.pitch=true", "train.max_steps=5",
                 "train.eval_every=100", "train.ckpt_every=5"], progress=False)
    ds = TTSDataset(tmp_path / "data")
    mcfg = load_train_config(None, ARGS + ["model.pitch=true"]).model_config(len(ds.symbols), ds.melspec.n_mels)
    b0 = load_checkpoint(base.checkpoint)["modules"]["tacotron"]
    for half in (False, True):
        art = export(base.checkpoint, tmp_path / f"tts-{half}.safetensors", half=half)
        model = DurationTacotron(mcfg)
        _load_init(model, str(art), ds)
        got = model.state_dict()
        for k, v in b0.items():
            if v.is_floating_point():
                want = v.half().float() if half else v
                assert got[k].dtype == torch.float32 and torch.equal(got[k], want), k
    other = SimpleNamespace(root="other", symbols=SymbolTable(ds.symbols.to_list()[:1] + ds.symbols.to_list()[:0:-1]),
                            melspec=ds.melspec)
    with pytest.raises(ConfigError, match="symbol table is not the one of other"):
        _load_init(DurationTacotron(mcfg), str(art), other)
    other = SimpleNamespace(root="other", symbols=ds.symbols,
                            melspec=dataclasses.replace(ds.melspec, sample_rate=ds.melspec.sample_rate * 2))
    with pytest.raises(ConfigError, match="mel analysis .* is not the one of other"):
        _load_init(DurationTacotron(mcfg), str(art), other)
    res = train(None, tmp_path / "data", tmp_path / "warm", ARGS + ["model.pitch=true", "train.max_steps=2",
                f"init_from='{art}'", "train.eval_every=100", "train.ckpt_every=2"], progress=False)
    assert res.status == "finished"
