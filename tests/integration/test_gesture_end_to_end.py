import json

import numpy as np
import pytest
from typer.testing import CliRunner

from text2behaviour.cli import app
from text2behaviour.core.checkpoints import load_checkpoint
from text2behaviour.core.train import TrainConfig
from text2behaviour.gesture.bvh import read_bvh, write_bvh
from text2behaviour.gesture.data import GestureDataConfig, prepare_gesture
from text2behaviour.gesture.inference import GestureModel
from text2behaviour.gesture.model import MoGlowConfig
from text2behaviour.gesture.synthetic import synthetic_corpus
from text2behaviour.gesture.train import GestureTrainConfig, export_checkpoint
from text2behaviour.gesture.train import train as train_gesture

TINY = MoGlowConfig(n_steps=2, hidden=24, cond_embed=24, control_past=2, control_future=4, prev_poses=2)


@pytest.fixture(scope="module")
def prepared(tmp_path_factory):
    d = tmp_path_factory.mktemp("gesture")
    synthetic_corpus(d / "corpus", n_clips=2, seconds=4.0, fps=40.0)
    prepare_gesture(d / "corpus", d / "prep", GestureDataConfig())
    return d


def test_prepare_outputs(prepared):
    recs = [json.loads(x) for x in (prepared / "prep" / "manifest.jsonl").read_text().splitlines()]
    # 2 files x 2 phases (40 -> 20 fps) x mirror
    assert len(recs) == 8 and {r["phase"] for r in recs} == {0, 1} and sum(r["mirrored"] for r in recs) == 4
    stats = json.loads((prepared / "prep" / "stats.json").read_text())
    assert stats["fps"] == 20.0 and stats["frames"] == 8 * 80
    for r in recs:
        pose = np.load(prepared / "prep" / r["pose"])
        ctrl = np.load(prepared / "prep" / r["control"])
        assert pose.shape[0] == ctrl.shape[0] == r["frames"] and ctrl.shape[1] == 27
    q = stats["style"]["quantiles"]
    assert q["names"] == ["height", "speed", "radius", "symmetry"] and len(q["levels"]) == 101


def test_train_nll_drops_export_and_sample(prepared, tmp_path):
    cfg = GestureTrainConfig(window=20, model=TINY,
                             train=TrainConfig(max_steps=80, batch_size=8, lr=3e-3, log_every=1, ckpt_every=80,
                                               eval_every=40))
    res = train_gesture(cfg, prepared / "prep", tmp_path / "run", progress=False)
    assert res.status == "finished" and res.step == 80
    lines = [json.loads(x) for x in (tmp_path / "run" / "metrics.jsonl").read_text().splitlines()]
    losses = [x["loss"] for x in lines if "loss" in x]
    evals = [x["eval"]["nll"] for x in lines if "eval" in x]
    assert len(evals) == 2 and evals[1] < evals[0]  # held-fixed windows, no pose dropout
    sample = read_bvh(tmp_path / "run" / "eval" / "step-00000080" / "sample.bvh")
    assert sample.n_frames == 80 and sample.fps == 20.0
    first, last = np.mean(losses[:5]), np.mean(losses[-5:])
    assert last < first - 0.2, (first, last)  # nats per frame and dimension
    art = export_checkpoint(load_checkpoint(res.checkpoint), tmp_path / "g.safetensors")
    g = GestureModel.from_artifact(art)
    assert g.style_names == ["height", "speed", "radius", "symmetry"] and g.fps == 20.0
    wav = np.random.default_rng(0).normal(0, 0.1, 22050 * 2 + 77).astype(np.float32)
    out = g.sample(wav, 22050, style={"speed": 0.85}, n_samples=2, seed=5)
    assert out.shape[:2] == (2, round(len(wav) / 22050 * 20))
    assert np.array_equal(out, g.sample(wav, 22050, style={"speed": 0.85}, n_samples=2, seed=5))
    b = g.to_bvh(out[0])
    p = write_bvh(tmp_path / "out.bvh", b)
    back = read_bvh(p)
    assert back.n_frames == out.shape[1] and back.skeleton.names == g.skeleton.names
    assert np.isfinite(back.positions()).all()


def test_cli_prepare_train_inspect(prepared, tmp_path):
    r = CliRunner()
    res = r.invoke(app, ["prepare", "gesture", str(prepared / "corpus"), "-o", str(tmp_path / "p"),
                         "--set", "mirror=false", "--set", "representation.preset=full"])
    assert res.exit_code == 0, res.output
    assert "wrote 4 clips" in res.output
    res = r.invoke(app, ["train", "gesture", "--data", str(tmp_path / "p"), "--run", str(tmp_path / "run"),
                         "--set", "window=10", "--set", "model.n_steps=1", "--set", "model.hidden=8",
                         "--set", "model.cond_embed=8", "--set", "train.max_steps=3", "--set", "train.batch_size=2"])
    assert res.exit_code == 0, res.output
    assert "finished at step 3" in res.output
    res = r.invoke(app, ["export", str(tmp_path / "run"), "-o", str(tmp_path / "g.safetensors")])
    assert res.exit_code == 0, res.output
    res = r.invoke(app, ["inspect", str(tmp_path / "g.safetensors"), "--json"])
    assert res.exit_code == 0, res.output
    d = json.loads(res.output)
    assert d["kind"] == "gesture" and d["fps"] == 20.0 and d["root"] == "hip_centric"
    assert d["style_calibration"] is None  # exported from training: no map until calibrate_style.py
    assert d["style_temperature_factors"] is False
    res = r.invoke(app, ["inspect", str(prepared / "corpus" / "clip_00.bvh")])
    assert res.exit_code == 0 and "160 frames at 40 fps = 4.000 s" in res.output and "ZXY" in res.output
    res = r.invoke(app, ["inspect", str(prepared / "corpus" / "clip_00.bvh"), "--json"])
    d = json.loads(res.output)
    assert d["joints"] == 19 and d["end_sites"] == 5 and d["frames"] == 160
    res = r.invoke(app, ["inspect", str(prepared / "corpus" / "clip_00.wav"), "--json"])
    assert res.exit_code == 0 and json.loads(res.output)["sample_rate"] == 16000
    bad = tmp_path / "bad.bvh"
    bad.write_text((prepared / "corpus" / "clip_00.bvh").read_text().replace("MOTION", "MOTON"))
    res = r.invoke(app, ["inspect", str(bad)])
    assert res.exit_code == 2 and "bad.bvh:" in res.output and "MOTION" in res.output
    res = r.invoke(app, ["train", "gesture", "--data", str(tmp_path / "nowhere"), "--run", str(tmp_path / "r2")])
    assert res.exit_code == 2 and "not a prepared gesture folder" in res.output


def test_velocity_root_lstm_student_t_with_energy_and_pitch(prepared, tmp_path):
    from text2behaviour.core.config import load_config

    dcfg = load_config(GestureDataConfig, None, ["representation.root=velocity", "representation.preset=full",
                                                  "control.energy=true", "control.pitch=true", "mirror=false",
                                                  "all_phases=false", "style.names=[\"speed\", \"symmetry\"]"])
    prepare_gesture(prepared / "corpus", tmp_path / "p", dcfg)
    cfg = load_config(GestureTrainConfig, None, ["window=16", "model.rnn=lstm", "model.prior=student_t",
                                                 "model.n_steps=2", "model.hidden=8", "model.cond_embed=0",
                                                 "train.max_steps=4", "train.batch_size=2", "train.ckpt_every=4"])
    res = train_gesture(cfg, tmp_path / "p", tmp_path / "run", progress=False)
    g = GestureModel.from_artifact(export_checkpoint(load_checkpoint(res.checkpoint), tmp_path / "v.safetensors"))
    assert g.style_names == ["speed", "symmetry"] and g.model.cfg.control_dim == 29
    assert g.representation.feature_names[:4] == ["root.v_side", "root.v_fwd", "root.height", "root.yaw_rate"]
    wav = np.random.default_rng(1).normal(0, 0.1, 16000 + 5).astype(np.float32)
    out = g.sample(wav, 16000, style={"speed": 30.0}, style_units="physical", seed=2, temperature=0.5)
    assert out.shape == (1, 20, g.representation.dim) and np.isfinite(out).all()
    b = g.to_bvh(out[0])
    assert b.n_frames == 20 and np.isfinite(b.positions()).all()
    with pytest.raises(Exception, match="unknown style 'height'.*speed, symmetry"):
        g.sample(wav, 16000, style={"height": 0.5})


def test_training_resumes_exactly(prepared, tmp_path):
    def cfg(steps):
        return GestureTrainConfig(window=12, model=TINY, train=TrainConfig(
            max_steps=steps, batch_size=4, lr=3e-3, log_every=1, ckpt_every=3, eval_every=1000))

    def losses(run):
        return [json.loads(x)["loss"] for x in (run / "metrics.jsonl").read_text().splitlines()]

    train_gesture(cfg(6), prepared / "prep", tmp_path / "a", progress=False)
    train_gesture(cfg(3), prepared / "prep", tmp_path / "b", progress=False)
    train_gesture(cfg(6), prepared / "prep", tmp_path / "b", progress=False)
    assert losses(tmp_path / "a") == losses(tmp_path / "b") and len(losses(tmp_path / "a")) == 6


def test_clips_shorter_than_the_window_are_used_whole(prepared, tmp_path):
    cfg = GestureTrainConfig(window=100, model=TINY, train=TrainConfig(max_steps=2, batch_size=3, ckpt_every=2))
    from text2behaviour.gesture.train import GestureTask

    task = GestureTask(prepared / "prep", cfg)
    assert len(task.recs) == 8  # every 80-frame clip, none dropped
    b = task.batch(1, __import__("torch").Generator().manual_seed(0))
    assert b["x"].shape[:2] == (8, 100) and b["mask"].sum(1).tolist() == [80.0] * 8  # no trainer: batch 8
    assert float(b["x"][:, 80:].abs().max()) == 0.0
    res = train_gesture(cfg, prepared / "prep", tmp_path / "run", progress=False)
    assert res.status == "finished" and np.isfinite(res.last_losses["loss"])


def test_calibrate_style_refits_only_the_controls_asked_in_the_evaluations_measure(prepared, tmp_path):
    """recipes/demo/calibrate_style.py --controls speed --measure independent: the speed row is
    refitted with evaluation/style_measure.py's quantities, every other row and factor is kept."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "recipes" / "demo"))
    from calibrate_style import main as calibrate

    cfg = GestureTrainConfig(window=20, model=TINY, train=TrainConfig(max_steps=3, batch_size=4, ckpt_every=3))
    res = train_gesture(cfg, prepared / "prep", tmp_path / "run", progress=False)
    art = export_checkpoint(load_checkpoint(res.checkpoint), tmp_path / "g.safetensors")
    corpus = prepared / "corpus"
    common = ["--recordings", str(corpus), "--clips", "1", "--samples", "1", "--grid=-0.5,0.5,1.5"]
    assert calibrate(["--model", str(art), "--out", str(tmp_path / "a.safetensors"), *common]) == 0
    a = GestureModel.from_artifact(tmp_path / "a.safetensors").calibration
    assert calibrate(["--model", str(tmp_path / "a.safetensors"), "--out", str(tmp_path / "b.safetensors"), *common,
                      "--controls", "speed", "--measure", "independent", "--reference", str(corpus)]) == 0
    b = GestureModel.from_artifact(tmp_path / "b.safetensors").calibration
    si = b.names.index("speed")
    for i in range(len(b.names)):
        if i != si:
            np.testing.assert_array_equal(b.inputs[i], a.inputs[i])
    assert not np.array_equal(b.inputs[si], a.inputs[si])  # another measure, another map
    assert b.info["refitted"] == ["speed"] and "style_measure" in b.info["measurement"]
    assert b.info["kept_from"]["command"] == a.info["command"]
    with pytest.raises(SystemExit, match="not a control"):
        calibrate(["--model", str(art), *common, "--controls", "tempo"])
    with pytest.raises(SystemExit, match="no map"):
        calibrate(["--model", str(art), *common, "--controls", "speed"])  # nothing to keep the others from
