"""evaluation/timing_report.py and speech_timing.pauses on motions whose timing is known."""

import math

import numpy as np
import pytest

from text2behaviour.evaluation.speech_timing import pauses
from text2behaviour.evaluation.timing_report import beat_align, kinematic_beats, lower_body, set_timing
from text2behaviour.gesture.bvh import BVH
from text2behaviour.gesture.synthetic import humanoid_skeleton

FPS, SR = 20.0, 16000


def test_pauses_are_silences_of_a_quarter_second_or_more():
    level = np.full(100, -20.0)
    level[10:14] = -60  # 0.2 s: a closure inside speech, not a pause
    level[40:46] = -60  # 0.3 s
    level[70:90] = -45  # 1 s at 25 dB under the speech level
    p = pauses(level, FPS)
    assert not p[10:14].any() and p[40:46].all() and p[70:90].all()
    assert p.sum() == 6 + 20


def test_beats_at_speed_minima_and_beat_align():
    t = np.arange(200) / FPS
    speed = 20 + 15 * np.cos(2 * np.pi * 1.0 * t)  # minima at 0.5, 1.5, ... s
    beats = kinematic_beats(speed, FPS)
    assert np.allclose(beats, np.arange(0.5, 9.6, 1.0), atol=0.05)
    assert beat_align(beats, beats + 0.02) > 0.95
    assert beat_align(beats, beats + 0.5) < 1e-5
    assert math.isnan(beat_align(beats, np.zeros(0)))


def _speech(seed: int, n_bursts: int = 4) -> tuple[np.ndarray, list[tuple[float, float]]]:
    """Noise bursts (speech) with silences between; the bursts' times."""
    rng = np.random.default_rng(seed)
    wav, times, t = [], [], 0.0
    for _ in range(n_bursts):
        sil, dur = rng.uniform(0.5, 1.2), rng.uniform(0.8, 2.0)
        wav += [1e-4 * rng.standard_normal(int(sil * SR)), 0.2 * rng.standard_normal(int(dur * SR))]
        times.append((t + sil, t + sil + dur))
        t += sil + dur
    wav.append(1e-4 * rng.standard_normal(int(0.8 * SR)))
    return np.concatenate(wav).astype(np.float32), times


def _moving(sk, n: int, times, follow: bool, seed: int) -> BVH:
    """A motion whose left forearm swings (fast hands) during the bursts when `follow`, else at
    random times; everything else at rest."""
    rng = np.random.default_rng(seed)
    m = sk.rest_motion(n)
    t = np.arange(n) / FPS
    active = np.zeros(n)
    spans = times if follow else [(s := rng.uniform(0, t[-1] - 1.5), s + 1.5) for _ in times]
    for a, b in spans:
        active[(t >= a) & (t < b)] = 1
    for side in ("Left", "Right"):
        j = sk.index(f"{side}ForeArm")
        m[:, sk.rotation_columns(j)[2]] = 40 * active * np.sin(2 * np.pi * 3 * t)
    return BVH(sk, 1 / FPS, m)


def test_set_timing_tells_a_motion_that_follows_the_speech_from_one_that_does_not():
    sk = humanoid_skeleton()
    pairs_follow, pairs_random = [], []
    for k in range(6):
        wav, times = _speech(k)
        n = int(len(wav) / SR * FPS)
        pairs_follow.append((_moving(sk, n, times, True, k), wav, SR))
        pairs_random.append((_moving(sk, n, times, False, k), wav, SR))
    f, r = set_timing(pairs_follow), set_timing(pairs_random)
    assert f["r0"] > 0.5 and f["speech_pause_ratio"] > 3
    assert r["r0"] < f["r0"] - 0.4 and r["speech_pause_ratio"] < f["speech_pause_ratio"] / 2
    assert len(f["corr"]) == len(f["lags_s"]) and abs(f["best_lag_s"]) <= 0.25


def test_the_shuffled_pairing_never_pairs_a_motion_with_its_own_recording():
    """Several samples of one recording share its audio: the shuffled baseline pairs each motion
    only with the other recordings' audio, so doubling every file leaves it unchanged (with the
    copies counted as other files, each motion would meet its own audio once in five)."""
    sk = humanoid_skeleton()
    pairs = []
    for k in range(3):
        wav, times = _speech(k)
        pairs.append((_moving(sk, int(len(wav) / SR * FPS), times, True, k), wav, SR))
    one = set_timing(pairs)
    two = set_timing([p for p in pairs for _ in range(2)])
    assert one["beat_align_shuffled"] == pytest.approx(two["beat_align_shuffled"], abs=1e-12)
    assert one["beat_align"] == pytest.approx(two["beat_align"], abs=1e-12)
    assert one["beat_align"] > one["beat_align_shuffled"]


def test_lower_body_sees_hips_sway_and_foot_sliding():
    sk = humanoid_skeleton()
    n = 80
    still = sk.rest_motion(n)
    sway = still.copy()
    cols = sk.position_columns(0)
    sway[:, cols[0]] += 3 * np.sin(np.arange(n) / FPS * 2 * np.pi * 0.5)
    a, b = lower_body(BVH(sk, 1 / FPS, still)), lower_body(BVH(sk, 1 / FPS, sway))
    assert a["hips_position_sd"] == 0 and b["hips_position_sd"] > 1.5
    if "foot_slide_cm_s" in b:  # the whole figure slides with the hips: the feet do
        assert b["foot_slide_cm_s"] > a.get("foot_slide_cm_s", 0.0) + 1.0
