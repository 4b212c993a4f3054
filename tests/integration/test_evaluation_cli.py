"""CLI: t2b train fgd / export / evaluate gesture, and one-line errors for bad inputs."""

import json

import numpy as np
from typer.testing import CliRunner

from text2behaviour.cli import app
from text2behaviour.core.io import write_json_atomic
from text2behaviour.gesture.bvh import write_bvh
from text2behaviour.gesture.synthetic import synthetic_motion

runner = CliRunner()


def _set(folder, seeds, amp=25.0, n=160, fps=20.0):
    folder.mkdir(parents=True, exist_ok=True)
    for s in seeds:
        write_bvh(folder / f"c{s}.bvh", synthetic_motion(n, fps=fps, seed=s, amplitude=amp))


def _styled(folder, levels):
    """One clip per requested speed quantile: motion amplitude grows with the request, so the
    realised speed should follow it; samples c0, c0_2 of one input for diversity."""
    folder.mkdir(parents=True, exist_ok=True)
    for k, q in enumerate(levels):
        write_bvh(folder / f"u{k}.bvh", synthetic_motion(160, fps=20, seed=50 + k, amplitude=5 + 40 * q))
        write_json_atomic(folder / f"u{k}.json", {"style": {"values": {"speed": q}, "units": "quantile"}})
    write_bvh(folder / "u0_2.bvh", synthetic_motion(160, fps=20, seed=99, amplitude=5 + 40 * levels[0]))


def test_train_export_and_evaluate(tmp_path):
    _set(tmp_path / "ref", range(6))
    _set(tmp_path / "good", range(10, 13))
    _set(tmp_path / "still", range(20, 23), amp=2.0)
    _styled(tmp_path / "styled", [0.1, 0.3, 0.5, 0.7, 0.9])
    r = runner.invoke(app, ["train", "fgd", "--data", str(tmp_path / "ref"), "--run", str(tmp_path / "run"),
                            "--set", "train.max_steps=40", "--set", "train.batch_size=8", "--set", "model.hidden=16",
                            "--set", "train.ckpt_every=40"])
    assert r.exit_code == 0, r.output
    r = runner.invoke(app, ["export", str(tmp_path / "run"), "-o", str(tmp_path / "fgd.safetensors")])
    assert r.exit_code == 0, r.output
    out = tmp_path / "rep"
    r = runner.invoke(app, ["evaluate", "gesture", "--ref", str(tmp_path / "ref"), "--sys", str(tmp_path / "good"),
                            "--sys", str(tmp_path / "still"), "--sys", str(tmp_path / "styled"),
                            "--fgd", str(tmp_path / "fgd.safetensors"), "--json", "-o", str(out)])
    assert r.exit_code == 0, r.output
    rep = json.loads(r.stdout)
    s = rep["systems"]
    assert s["reference"]["hellinger_all_joints"] == 0.0 and s["reference"]["fgd"] < 1e-6
    assert s["good"]["hellinger_all_joints"] < s["still"]["hellinger_all_joints"]
    assert s["good"]["fgd"] < s["still"]["fgd"]
    assert s["still"]["jerk_mean"] < s["reference"]["jerk_mean"]
    pk = s["still"]["hand_peak_velocity"]
    assert pk["n"] == 3 and pk["min"] <= pk["mean"] <= pk["max"] < s["good"]["hand_peak_velocity"]["mean"]
    adh = s["styled"]["style_adherence"]["speed"]
    assert adh["n"] == 5 and adh["pearson_r"] > 0.9
    assert s["styled"]["diversity"] > 0 and s["styled"]["diversity_inputs"] == 1
    for png in ("hand_speed.png", "gesture_space.png", "style_response.png"):
        assert (out / png).read_bytes()[:4] == b"\x89PNG"
    md = (out / "report.md").read_text()
    assert "| still |" in md and "Style adherence" in md and "hand peak velocity" in md


def test_bad_inputs_are_one_line_errors(tmp_path):
    _set(tmp_path / "ref", range(2))
    r = runner.invoke(app, ["evaluate", "gesture", "--ref", str(tmp_path / "nope"), "--sys", str(tmp_path / "ref"),
                            "-o", str(tmp_path / "o")])
    assert r.exit_code == 2 and "nope: motion folder not found" in r.output and len(r.output.strip().splitlines()) == 1
    (tmp_path / "empty").mkdir()
    r = runner.invoke(app, ["evaluate", "gesture", "--ref", str(tmp_path / "ref"), "--sys", str(tmp_path / "empty"),
                            "-o", str(tmp_path / "o")])
    assert r.exit_code == 2 and "no .bvh files" in r.output
    r = runner.invoke(app, ["evaluate", "gesture", "--ref", str(tmp_path / "ref"), "--sys", str(tmp_path / "ref"),
                            "--fgd", str(tmp_path / "missing.safetensors"), "-o", str(tmp_path / "o")])
    assert r.exit_code == 2 and "FGD model file not found" in r.output
    r = runner.invoke(app, ["train", "fgd", "--data", str(tmp_path / "empty"), "--run", str(tmp_path / "run")])
    assert r.exit_code == 2 and "no .bvh files" in r.output
    r = runner.invoke(app, ["evaluate", "tts", "--models", str(tmp_path / "none"), "--prompts", str(tmp_path / "p.txt"),
                            "-o", str(tmp_path / "o")])
    assert r.exit_code == 2 and "prompt file not found" in r.output
    (tmp_path / "p.txt").write_text("Hello.\n")
    r = runner.invoke(app, ["evaluate", "tts", "--models", str(tmp_path / "empty"),
                            "--prompts", str(tmp_path / "p.txt"), "-o", str(tmp_path / "o")])
    assert r.exit_code == 2 and "no TTS artifact" in r.output


def test_noise_raises_metrics_monotonically(tmp_path):
    """Hellinger and jerk grow with added positional noise (a sanity check of the pipeline)."""
    from text2behaviour.evaluation import gesture_metrics as gm

    pos = synthetic_motion(400, fps=20, seed=3).positions()
    ref, _ = gm.speed_histogram(gm.joint_speeds(pos), 0.05)
    rng = np.random.default_rng(0)
    hs, js = [], []
    for sd in (0.05, 0.5, 2.0):
        noisy = pos + rng.normal(0, sd, pos.shape)
        h, _ = gm.speed_histogram(gm.joint_speeds(noisy), 0.05)
        hs.append(gm.hellinger(ref, h))
        js.append(gm.jerk(noisy, 20).mean())
    assert hs == sorted(hs) and js == sorted(js)


def test_evaluate_gesture_reports_timing_against_the_recordings(tmp_path):
    """With recordings (beside the reference BVHs, in --audio for the system's), the report gains
    the timing and lower-body tables and timing.png; a motion that follows its speech scores a
    higher r at lag 0 and speech/pause ratio than one moving at random times."""
    from tests.unit.test_evaluation_timing import SR, _moving, _speech
    from text2behaviour.core.audio import write_wav
    from text2behaviour.gesture.synthetic import humanoid_skeleton

    sk = humanoid_skeleton()
    ref, sys_, audio = tmp_path / "ref", tmp_path / "sys", tmp_path / "audio"
    for d in (ref, sys_, audio):
        d.mkdir()
    for k in range(4):
        wav, times = _speech(k)
        n = int(len(wav) / SR * 20)
        write_bvh(ref / f"u{k}.bvh", _moving(sk, n, times, True, k))
        write_wav(ref / f"u{k}.wav", wav, SR)
        write_bvh(sys_ / f"u{k}.bvh", _moving(sk, n, times, False, k))
        write_wav(audio / f"u{k}.wav", wav, SR)
    r = runner.invoke(app, ["evaluate", "gesture", "--ref", str(ref), "--sys", str(sys_), "--audio", str(audio),
                            "-o", str(tmp_path / "rep")])
    assert r.exit_code == 0, r.output
    rep = json.loads((tmp_path / "rep" / "report.json").read_text())
    t = rep["timing"]
    assert set(t) == {"reference", "sys"}
    assert t["reference"]["r0"] > t["sys"]["r0"] + 0.3
    assert t["reference"]["pause_speed"] == 0.0  # still hands in every pause: the ratio is infinite (null)
    assert t["reference"]["speech_pause_ratio"] is None and t["sys"]["speech_pause_ratio"] < 3
    assert "timing.png" in rep["plots"] and (tmp_path / "rep" / "timing.png").is_file()
    md = (tmp_path / "rep" / "report.md").read_text()
    assert "## Timing against the speech" in md and "## Lower body" in md
    bad = runner.invoke(app, ["evaluate", "gesture", "--ref", str(ref), "--sys", str(sys_), "--audio",
                              str(tmp_path / "nope"), "-o", str(tmp_path / "rep2")])
    assert bad.exit_code == 2 and "--audio folder not found" in bad.output
