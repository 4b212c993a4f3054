import json
import sys
from pathlib import Path

import numpy as np
import pytest
import soundfile as sf
import torch
from typer.testing import CliRunner

from text2behaviour.cli import app
from text2behaviour.core import model_lookup
from text2behaviour.core.artifacts import load_artifact
from text2behaviour.core.checkpoints import load_checkpoint
from text2behaviour.core.errors import ArtifactError
from text2behaviour.core.features import MelSpec
from text2behaviour.vocoder import load_vocoder
from text2behaviour.vocoder.hifigan import HiFiGANConfig, HiFiGANGenerator

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "unit"))
from test_vocoder_train import TINY, TINY_SPEC, make_corpus  # noqa: E402  (tiny config + corpus shared with the unit tests)

runner = CliRunner()


def _ok(args):
    r = runner.invoke(app, args)
    assert r.exit_code == 0, r.output
    return r.output


def test_train_quick_export_load_vocode(tmp_path):
    data = make_corpus(tmp_path / "wavs", n=3)
    run = tmp_path / "run"
    sets = [x for s in TINY + ["train.max_steps=12"] for x in ("--set", s)]
    out = _ok(["train", "vocoder", "--data", str(data), "--run", str(run), "--quick", *sets])
    assert "finished at step 12" in out and (run / "ckpt-00000012.pt").exists()
    rows = [json.loads(x) for x in (run / "metrics.jsonl").read_text().splitlines()]
    assert rows[-1]["loss"] < rows[0]["loss"]
    art = tmp_path / "vocoder-tiny.safetensors"
    _ok(["export", str(run), "-o", str(art)])
    a = load_artifact(art, kind="vocoder")
    assert a.meta["name"] == "hifigan-quick" and a.meta["quick"] is True
    assert MelSpec.from_dict(a.meta["melspec"]) == MelSpec(**TINY_SPEC)
    assert not any("parametrizations" in k for k in a.tensors)  # weight norm removed, no discriminators
    voc = load_vocoder(str(art))
    assert voc.sample_rate == 8000 and voc.name == "hifigan-quick"
    # export -> load gives the checkpoint generator's output exactly
    state = load_checkpoint(run / "ckpt-00000012.pt")
    g = HiFiGANGenerator(HiFiGANConfig(**a.config))
    g.load_state_dict(state["modules"]["generator"])
    mel = torch.randn(2, 20, 11) - 3
    with torch.no_grad():
        y_wn = g(mel).squeeze(1).clamp(-1, 1)
        g.remove_weight_norm()
        y_plain = g(mel).squeeze(1).clamp(-1, 1)
    y = voc(mel)
    assert torch.equal(y, y_plain)
    assert torch.allclose(y, y_wn, atol=1e-5)
    # copy synthesis from a 16 kHz file through the exported model
    wav_out = tmp_path / "out.wav"
    _ok(["vocode", str(data / "utt0.wav"), "-o", str(wav_out), "--vocoder", str(art)])
    x, sr = sf.read(wav_out)
    assert sr == 8000 and len(x) == 8000 // 64 * 64


def test_vocode_griffinlim_any_rate(tmp_path):
    sr = 16000
    t = np.arange(sr) / sr
    sf.write(tmp_path / "in.wav", (0.3 * np.sin(2 * np.pi * 220 * t)).astype(np.float32), sr)
    out = _ok(["vocode", str(tmp_path / "in.wav"), "-o", str(tmp_path / "o.wav"), "--iters", "4"])
    assert "griffinlim" in out
    y, sr2 = sf.read(tmp_path / "o.wav")
    assert sr2 == 22050 and len(y) == MelSpec().num_frames(22050) * 256
    r = runner.invoke(app, ["vocode", str(tmp_path / "missing.wav"), "-o", str(tmp_path / "x.wav")])
    assert r.exit_code != 0 and "missing.wav" in r.output


def test_hifigan_default_missing_is_a_clear_error(tmp_path, monkeypatch):
    monkeypatch.setattr(model_lookup, "SHIPPED_MODELS", tmp_path)
    monkeypatch.delenv("T2B_MODELS", raising=False)
    with pytest.raises(ArtifactError, match="no HiFi-GAN vocoder is installed"):
        load_vocoder("hifigan")
    r = runner.invoke(app, ["vocode", "x.wav", "-o", str(tmp_path / "o.wav"), "--vocoder", "hifigan"])
    assert r.exit_code == 3 and "no HiFi-GAN vocoder is installed" in r.output
    r = runner.invoke(app, ["vocode", "x.wav", "-o", "o.wav", "--vocoder", "hifigan", "--iters", "3"])
    assert r.exit_code != 0
    with pytest.raises(ArtifactError, match="not found"):
        load_vocoder(str(tmp_path / "nope.safetensors"))
