"""Issue 30's diagnosis: does the gesture model use its audio, and are features and frames aligned?

Alignment (every path that pairs speech features with motion frames): feature frame k is the audio
around k / fps at any sample rate; audio delayed by k frames gives features and control windows
delayed by exactly k frames in GestureModel.sample (numpy and torch engines) and in the streaming
sampler; the look-ahead rows of a window hold *future* frames; prepared training clips (phases,
mirrors, resampled rates) and GestureTask's windows keep feature and motion rows paired.

Audio use by the shipped model (LibriVox clips; skipped without pocketsphinx-testdata): its output
changes with its features, but its timing does not follow them: those tests are strict xfails with
the measured figures (benchmarks/gesture_audio_use.py, docs/gesture.md "Does the model use the
audio?"); tests/integration/test_gesture_audio_response.py shows the same checks pass for a small
model trained where hand speed follows loudness.
"""

import json

import numpy as np
import pytest

from text2behaviour.core.audio import read_audio, write_wav
from text2behaviour.core.model_lookup import SHIPPED_MODELS
from text2behaviour.evaluation.audio_use import (
    audio_effects,
    control_features,
    replace_features,
    sample_with,
)
from text2behaviour.evaluation.mos import librivox_clips
from text2behaviour.evaluation.speech_timing import hand_speed
from text2behaviour.gesture.bvh import BVH, write_bvh
from text2behaviour.gesture.control import speech_features
from text2behaviour.gesture.inference import GestureModel
from text2behaviour.gesture.stream import MotionStream
from text2behaviour.gesture.synthetic import humanoid_skeleton

SHIPPED = SHIPPED_MODELS / "gesture-demo.safetensors"
needs_shipped = pytest.mark.skipif(not SHIPPED.is_file(), reason="no shipped gesture model")
CLIPS = librivox_clips()
needs_librivox = pytest.mark.skipif(not CLIPS, reason="pocketsphinx-testdata LibriVox clips not installed")


@pytest.fixture(scope="module")
def shipped():
    return GestureModel.from_artifact(SHIPPED)


@pytest.fixture(scope="module")
def shipped_torch():
    return GestureModel.from_artifact(SHIPPED, engine="torch")


def bursts(sr: int, seconds: float, times_s, length_s: float = 0.005) -> np.ndarray:
    """Silence with a short Hann-shaped 1 kHz burst centred on each of `times_s`."""
    wav = np.zeros(int(round(seconds * sr)), np.float32)
    h = max(1, int(round(length_s * sr / 2)))
    shape = np.hanning(2 * h + 1)
    for t in times_s:
        c = int(round(t * sr))
        i = np.arange(c - h, c + h + 1)
        wav[i] += (0.5 * shape * np.sin(2 * np.pi * 1000 * i / sr)).astype(np.float32)
    return wav


def speechlike(sr: int, seconds: float, seed: int = 0) -> np.ndarray:
    """Noise under a syllable-rate envelope with pauses: every frame's features differ."""
    rng = np.random.default_rng(seed)
    t = np.arange(int(seconds * sr)) / sr
    env = np.clip(np.sin(2 * np.pi * 3.1 * t) + 0.6 * np.sin(2 * np.pi * 0.37 * t + 1), 0, None) + 1e-3
    return (0.2 * env * rng.standard_normal(len(t))).astype(np.float32)


def energy(feats: np.ndarray) -> np.ndarray:
    return np.asarray(feats).mean(-1)


# ---------------------------------------------------------------- feature hop and direction
@pytest.mark.parametrize("sr", [16000, 22050, 44100])
@pytest.mark.parametrize("fps", [20.0, 30.0])
def test_feature_frame_k_is_the_audio_at_k_over_fps(sr, fps):
    """The feature hop is the motion frame period at any sample rate: a burst at t lands on the
    frame nearest t * fps (bursts between frame times included), and D s give round(D * fps) frames."""
    frames = [7, 23, 41, 58]
    times = [(k + d) / fps for k, d in zip(frames, (0.0, 0.2, -0.3, 0.4), strict=True)]
    seconds = 3.37
    f = speech_features(bursts(sr, seconds, times), sr, fps)
    assert len(f) == round(seconds * fps)
    e = energy(f)
    found = [i for i in range(len(e)) if e[i] > e.min() + 1.0 and e[i] >= e[max(0, i - 1): i + 2].max()]
    assert found == frames


@pytest.mark.parametrize("k", [1, 7])
@pytest.mark.parametrize("fps", [20.0, 25.0])
def test_audio_delayed_by_k_frames_delays_the_features_by_k(k, fps):
    sr = 16000  # the features' own rate: k frames are a whole number of samples, so the match is exact
    wav = speechlike(sr, 3.0)
    hop = int(sr / fps)
    delayed = np.concatenate([np.zeros(k * hop, np.float32), wav])
    a, b = speech_features(wav, sr, fps), speech_features(delayed, sr, fps)
    assert len(b) == len(a) + k
    np.testing.assert_allclose(b[k:], a, atol=1e-4)
    np.testing.assert_allclose(b[:k], speech_features(np.zeros(hop * k, np.float32), sr, fps), atol=1e-6)


def capture_windows(g, monkeypatch) -> list:
    """Record the control windows GestureModel.sample or MotionStream hands to the sampler."""
    seen = []
    if g.engine == "numpy":
        make = g.model.sampler

        def sampler(n):
            s = make(n)
            run = s.run

            def recording_run(z, windows, style=None):
                seen.append(np.array(windows))
                return run(z, windows, style)

            s.run = recording_run
            return s

        monkeypatch.setattr(g.model, "sampler", sampler)
    else:
        from text2behaviour.gesture import sampler as torch_sampler

        generate = torch_sampler.generate

        def recording_generate(model, z, control, style=None):
            seen.append(control.numpy().copy())
            return generate(model, z, control, style)

        monkeypatch.setattr(torch_sampler, "generate", recording_generate)
    return seen


@needs_shipped
@pytest.mark.parametrize("engine", ["numpy", "torch"])
def test_sample_sees_the_control_window_shifted_by_k(engine, shipped, shipped_torch, monkeypatch):
    g = shipped if engine == "numpy" else shipped_torch
    c, sr, k = g.model.cfg, 16000, 6
    wav = speechlike(sr, 4.0, seed=1)
    seen = capture_windows(g, monkeypatch)
    g.sample(wav, sr, seed=0)
    g.sample(np.concatenate([np.zeros(k * 800, np.float32), wav]), sr, seed=0)
    a, b = seen
    n = round(4.0 * g.fps)
    assert a.shape == (n, c.control_window, c.control_dim) and b.shape == (n + k, *a.shape[1:])
    np.testing.assert_allclose(b[k:], a, atol=1e-4)  # window t + k of the delayed audio is window t
    np.testing.assert_allclose(a, g.control_windows(wav, sr, n), atol=1e-6)


@needs_shipped
def test_the_look_ahead_sees_the_future(shipped, monkeypatch):
    """Window row control_past + j of frame t holds frame t + j: a burst at frame b is in the last
    row of frame b - control_future's window (heard 1 s ahead) and in the first row of frame
    b + control_past's; no other frame's window holds it."""
    g, sr = shipped, 16000
    c, b = g.model.cfg, 50
    seen = capture_windows(g, monkeypatch)
    g.sample(bursts(sr, 5.0, [b / g.fps]), sr, seed=0)
    e = energy(seen[0])  # (frames, window rows)
    hit = e > e.min() + 1.0
    rows = {t: list(np.nonzero(hit[t])[0]) for t in range(len(e)) if hit[t].any()}
    assert rows == {t: [c.control_past + b - t] for t in range(b - c.control_future, b + c.control_past + 1)}
    assert rows[b - c.control_future] == [c.control_window - 1] and rows[b] == [c.control_past]


@needs_shipped
@pytest.mark.parametrize("engine", ["numpy", "torch"])
def test_stream_sees_the_offline_windows_and_the_shift(engine, shipped, shipped_torch, monkeypatch):
    g = shipped if engine == "numpy" else shipped_torch
    c, sr, k = g.model.cfg, 16000, 5
    wav = speechlike(sr, 3.0, seed=2)
    n = round(3.0 * g.fps)

    def stream_windows(w):
        seen = []
        ms = MotionStream(g, sr, seed=0)
        if g.engine == "numpy":
            run = ms._sampler.run

            def recording_run(z, windows, style=None):
                seen.extend(np.array(windows))
                return run(z, windows, style)

            ms._sampler.run = recording_run
        else:
            step = ms._sampler.step

            def recording_step(z, window, style=None):
                seen.append(window.numpy().copy())
                return step(z, window, style)

            ms._sampler.step = recording_step
        for piece in np.array_split(w, 7):
            ms.add_audio(piece)
            ms.generate()
        ms.generate(final=True)
        return np.stack(seen)

    a = stream_windows(wav)
    assert a.shape == (n, c.control_window, c.control_dim)
    np.testing.assert_allclose(a, g.control_windows(wav, sr, n), atol=1e-5)
    b = stream_windows(np.concatenate([np.zeros(k * 800, np.float32), wav]))
    np.testing.assert_allclose(b[k:], a, atol=1e-4)


# ---------------------------------------------------------------- training data pairing
def spiky_pair(folder, name: str, fps: float, seconds: float, spikes: dict, burst_times):
    """NAME.bvh at `fps`: rest pose, LeftForeArm Z angle = spikes[frame] degrees; NAME.wav: bursts."""
    sk = humanoid_skeleton()
    n = int(round(seconds * fps))
    b = BVH(sk, 1.0 / fps, sk.rest_motion(n))
    a = b.get_euler("LeftForeArm")
    for f, deg in spikes.items():
        a[f, 0] = deg
    b.set_euler("LeftForeArm", a)
    write_bvh(folder / f"{name}.bvh", b)
    write_wav(folder / f"{name}.wav", bursts(16000, seconds, burst_times), 16000)


def test_prepared_clips_and_training_windows_keep_features_and_motion_paired(tmp_path):
    """A pose spike and an audio burst at the same time stay on the same row through prepare
    (40 -> 20 fps phases, 30 -> 20 fps slerp resampling, mirrors, cached .npy) and GestureTask's
    training windows (x, previous poses, control window rows past / future)."""
    from text2behaviour.gesture.data import prepare_gesture
    from text2behaviour.gesture.model import MoGlowConfig
    from text2behaviour.gesture.train import GestureTask, GestureTrainConfig

    corpus = tmp_path / "corpus"
    corpus.mkdir()
    f40 = 74  # 40 fps frames 74, 75: row 37 of both 20 fps phases (1.85 s and 1.875 s)
    spiky_pair(corpus, "a40", 40.0, 4.0, {f40: 40.0, f40 + 1: 40.0}, [(f40 + 0.5) / 40])
    spiky_pair(corpus, "b30", 30.0, 4.0, {44: 15.0, 45: 40.0, 46: 15.0}, [1.5])  # 1.5 s: row 30 at 20 fps
    prepare_gesture(corpus, tmp_path / "prep")
    recs = [json.loads(x) for x in (tmp_path / "prep" / "manifest.jsonl").read_text().splitlines()]
    assert sorted((r["id"], r["offset_s"]) for r in recs) == [
        ("a40_p0", 0.0), ("a40_p0_m", 0.0), ("a40_p1", 0.025), ("a40_p1_m", 0.025), ("b30_p0", 0.0), ("b30_p0_m", 0.0)]
    want = {"a40": f40 // 2, "b30": 30}
    for r in recs:
        pose = np.load(tmp_path / "prep" / r["pose"])
        ctrl = np.load(tmp_path / "prep" / r["control"])
        assert len(pose) == len(ctrl) == r["frames"]
        spike = int(np.argmax(np.abs(pose - np.median(pose, 0)).sum(1)))
        burst = int(np.argmax(energy(ctrl)))
        assert spike == burst == want[r["id"][:3]], r["id"]

    cfg = GestureTrainConfig(window=20, model=MoGlowConfig(n_steps=1, hidden=8, cond_embed=8, prev_poses=2,
                                                           control_past=2, control_future=4))
    task = GestureTask(tmp_path / "prep", cfg)
    m = task.model_cfg
    for r in task.recs:
        row = want[r["id"][:3]]
        s = row - 9
        x, prev, cwin, _, mask = task.window_arrays(r, s, cfg.window)
        pose = task.pose_stats.normalize(np.load(tmp_path / "prep" / r["pose"]))
        ctrl = task.ctrl_stats.normalize(np.load(tmp_path / "prep" / r["control"]))
        assert mask.all()
        np.testing.assert_allclose(x, pose[s: s + cfg.window], atol=1e-6)
        np.testing.assert_allclose(prev[:, -1], pose[s - 1: s - 1 + cfg.window], atol=1e-6)
        for j in range(-m.control_past, m.control_future + 1):
            np.testing.assert_allclose(cwin[:, m.control_past + j], ctrl[s + j: s + j + cfg.window], atol=1e-6)
        assert int(np.argmax(np.abs(x - np.median(x, 0)).sum(1))) == 9
        e = energy(cwin)
        hit = e > e.min() + 1.0
        # frame s + i's window holds the burst at row past + (9 - i): future rows before it, past rows after
        assert {i: list(np.nonzero(hit[i])[0]) for i in range(cfg.window) if hit[i].any()} == {
            i: [m.control_past + 9 - i] for i in range(9 - m.control_future, 9 + m.control_past + 1)}


# ---------------------------------------------------------------- audio use by the shipped model
@pytest.fixture(scope="module")
def librivox():
    return [read_audio(p) for p, _ in CLIPS]


@pytest.fixture(scope="module")
def effects(shipped, librivox):
    return audio_effects(shipped, librivox, n_samples=8)


@needs_shipped
@needs_librivox
def test_shipped_model_output_depends_on_its_features(shipped, librivox, effects):
    """Zeroed, shuffled and another recording's features each change the sampled motion: with the
    same latents the 1 s hand-speed curve moves by 6.3-7.1 cm/s RMS (5 clips x 8 latents); with the
    same latents and features it is identical (the floor is exactly 0), another latent moves it 11."""
    w, sr = librivox[0]
    f = control_features(shipped, w, sr, round(len(w) / sr * shipped.fps))
    a, b = (sample_with(shipped, w, sr, f, 2, seed=3) for _ in range(2))
    assert np.array_equal(a, b)
    assert not np.array_equal(a, sample_with(shipped, w, sr, replace_features("shuffled", f), 2, seed=3))
    for k in ("zero", "shuffled", "other"):
        assert effects[k]["rms"] > 3.0, (k, effects[k])
    assert effects["floor"]["rms"] > 3.0
    # the timing test's noise floor: two latent sets of one input do not differ "measurably" in r0
    assert abs(effects["floor"]["t"]) < 3.0, effects["floor"]


@needs_shipped
@needs_librivox
@pytest.mark.xfail(strict=True, reason="issue 30: the shipped model's motion timing does not follow its audio "
                   "(r0 real - zero / shuffled / other: t = +1.2 / -1.8 / -1.5; docs/gesture.md)")
@pytest.mark.parametrize("kind", ["zero", "shuffled", "other"])
def test_shipped_model_timing_follows_its_audio(kind, effects):
    """The loudness / hand-speed correlation at lag 0 must fall measurably when the features lose
    their timing: the mean paired drop r0(real) - r0(kind) (same latents, 5 clips x 8) over 3 of
    its standard errors (one-sided p < 0.002), while two latent sets of the same real input differ
    by less (measured t = 0.9; the per-sample sd of r0 is 0.3-0.46)."""
    assert effects[kind]["t"] > 3.0, effects[kind]


@needs_shipped
@needs_librivox
@pytest.mark.xfail(strict=True, reason="issue 30: audio delayed by 10 frames does not delay the shipped model's "
                   "hand-speed curve (best-aligning lag 0 frames)")
def test_shipped_model_motion_moves_with_delayed_audio(effects):
    assert abs(effects["shift_lag"] - 10) <= 3, effects["shift_lag"]


def test_hand_speed_is_measured_from_the_bvh():
    """evaluation.speech_timing's hand speed is the body-frame FK speed of both hands (cm/s)."""
    sk = humanoid_skeleton()
    b = BVH(sk, 1 / 20, sk.rest_motion(21))
    a = b.get_euler("LeftForeArm")
    a[:, 0] = np.linspace(0, 90, 21)  # the forearm (hand 25 cm out) turns 90 deg in 1 s
    b.set_euler("LeftForeArm", a)
    v = hand_speed(b)  # the left hand moves at 25 * pi / 2 cm/s, the right one not at all
    np.testing.assert_allclose(v, 25 * 2 * np.sin(np.radians(90 / 20) / 2) * 20 / 2, rtol=1e-6)
