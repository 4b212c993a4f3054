"""A small MoGlow trained (about 15 s on one thread) on synthetic clips in which the hand speed is a
known function of loudness (forearms swing at 2 Hz with an amplitude linear in the audio's level in
dB; still in pauses) reproduces that relation from unseen audio: the correlation of 1 s loudness
and 1 s hand speed is >= 0.8 (measured 0.92 at the default temperature, 0.87-0.94 per sample;
the corpus itself 0.998), and the checks that the shipped model fails
(tests/unit/test_gesture_audio_use.py: timing follows the features, motion moves with delayed
audio) pass for it, so they can pass. Its teacher-forced likelihood, computed with the inference
path's features, is highest with the audio unshifted: training and inference pair the same rows.
"""

import numpy as np
import pytest

from text2behaviour.core.audio import write_wav
from text2behaviour.core.checkpoints import load_checkpoint
from text2behaviour.core.config import load_config
from text2behaviour.evaluation.audio_use import audio_effects, control_features, teacher_forced_nll
from text2behaviour.evaluation.speech_timing import timing_stats
from text2behaviour.gesture.bvh import BVH, write_bvh
from text2behaviour.gesture.data import GestureDataConfig, prepare_gesture
from text2behaviour.gesture.inference import GestureModel
from text2behaviour.gesture.synthetic import humanoid_skeleton
from text2behaviour.gesture.train import GestureTrainConfig, export_checkpoint, train

FPS, SR = 20.0, 16000


def loud_clip(seed: int, seconds: float) -> tuple[BVH, np.ndarray]:
    """Levels held 0.6-2 s (30 % pauses at level 0, else 0.2-1); audio: noise at -60 + 50 x level dB;
    motion: both forearms' Z angle 40 x level x sin(2 pi 2 t) degrees, everything else at rest."""
    rng = np.random.default_rng(seed)
    n = int(seconds * FPS)
    level = np.zeros(n)
    t = 0
    while t < n:
        d = int(rng.uniform(0.6, 2.0) * FPS)
        level[t: t + d] = 0.0 if rng.random() < 0.3 else rng.uniform(0.2, 1.0)
        t += d
    level = np.convolve(level, np.ones(3) / 3, mode="same")
    sk = humanoid_skeleton()
    b = BVH(sk, 1 / FPS, sk.rest_motion(n))
    swing = np.sin(2 * np.pi * 2.0 * np.arange(n) / FPS)
    for side, sign in (("Left", 1.0), ("Right", -1.0)):
        a = b.get_euler(f"{side}ForeArm")
        a[:, 0] = sign * 40.0 * level * swing
        b.set_euler(f"{side}ForeArm", a)
    ts = np.arange(int(seconds * SR)) / SR
    db = -60.0 + 50.0 * np.interp(ts, np.arange(n) / FPS, level)
    return b, (10 ** (db / 20) * rng.standard_normal(len(ts))).astype(np.float32)


def train_small(d):
    """Corpus of 6 x 20 s loud_clip()s in d/corpus, trained 400 steps; returns the artifact path."""
    (d / "corpus").mkdir()
    for i in range(6):
        b, w = loud_clip(i, 20.0)
        write_bvh(d / "corpus" / f"c{i}.bvh", b)
        write_wav(d / "corpus" / f"c{i}.wav", w, SR)
    # forearms only (the model's whole pose); symmetry is the one style (constant here, so uninformative)
    prepare_gesture(d / "corpus", d / "prep", load_config(GestureDataConfig, None, [
        'style.names=["symmetry"]', "mirror=false", 'representation.include=["ForeArm"]']))
    cfg = load_config(GestureTrainConfig, None, [
        "window=40", "model.n_steps=2", "model.hidden=32", "model.cond_embed=32", "model.prev_poses=2",
        "model.control_past=2", "model.control_future=2", "train.max_steps=400", "train.batch_size=16",
        "train.lr=3e-3", "train.schedule=constant", "train.ckpt_every=400", "train.log_every=100",
        "train.eval_every=100000", "train.num_threads=1"])
    res = train(cfg, d / "prep", d / "run", progress=False)
    return export_checkpoint(load_checkpoint(res.checkpoint), d / "g.safetensors")


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    return train_small(tmp_path_factory.mktemp("audio-response"))


def test_hand_speed_follows_loudness_at_inference(trained):
    g = GestureModel.from_artifact(trained)
    unseen = [loud_clip(100 + k, 20.0) for k in range(3)]
    data = [timing_stats(b, w, SR)["r0"] for b, w in unseen]
    assert min(data) > 0.95  # the relation the corpus holds
    r = [timing_stats(g.to_bvh(x), w, SR)["r0"] for k, (_, w) in enumerate(unseen)
         for x in g.sample(w, SR, seed=k, n_samples=2)]  # default temperature and smoothing
    assert np.mean(r) >= 0.8 and min(r) > 0.6, np.round(r, 2)

    eff = audio_effects(g, [(w, SR) for _, w in unseen], n_samples=4)
    assert abs(eff["floor"]["t"]) < 3.0, eff["floor"]
    for k in ("zero", "shuffled", "other"):  # the checks the shipped model fails (measured t 15-18)
        assert eff[k]["t"] > 3.0 and eff[k]["dr0"] > 0.3, (k, eff[k])
    assert abs(eff["shift_lag"] - 10) <= 3, eff["shift_lag"]


def test_training_and_inference_pair_the_same_rows(trained):
    """Mean teacher-forced NLL over 3 unseen clips against the audio shifted by k frames: lowest
    within one frame of k = 0 and rising away from it (the exact row pairing of the training data
    is tests/unit/test_gesture_audio_use.py's; levels held 0.6-2 s make the curve this broad)."""
    g = GestureModel.from_artifact(trained, engine="torch")
    clips = [loud_clip(k, 20.0) for k in (7, 8, 9)]
    nll = {k: np.mean([teacher_forced_nll(g, b, control_features(g, w, SR, b.n_frames, k), window=40)
                       for b, w in clips]) for k in range(-6, 7)}
    assert abs(min(nll, key=nll.get)) <= 1, nll
    assert min(nll[-4], nll[4]) > nll[0] + 0.01 and min(nll[-6], nll[6]) > min(nll[-4], nll[4]), nll
