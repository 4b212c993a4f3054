"""Gesture planning: styles, phrases, beat strokes (preparation, stroke, recoil), holds,
retractions to rest, head nods and breathing, as continuous curves of time.

Hand targets live in the chest frame (the Spine2 joint: x to the character's left, y up, z
forward, centimetres), so torso sway carries the hands along.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np

from .curves import Keyframes, SmoothNoise, bumps, min_jerk
from .prosody import Events, Prosody, beat_candidates, segments

__all__ = ["Style", "CONTROLS", "StyleCurves", "piecewise", "mirror_correlation", "Plan", "make_plan", "hold_position",
           "rest_position"]

CONTROLS = ("height", "speed", "radius", "symmetry")
V_MAX = 250.0  # peak wrist speed of one planned move (cm/s); beat strokes in mocap reach 1-3 m/s


@dataclass
class Style:
    """Style of one utterance. Controls in [0, 1]; `drift` is the amplitude of their slow
    variation within the utterance (periods 5-12 s). With `segments` (what make_motion.py
    samples), each control also jumps to a new independent value every 2.5-6 s (its own
    boundaries per control), so one clip shows several styles over the same kind of speech."""

    height: float = 0.5
    speed: float = 0.5
    radius: float = 0.5
    symmetry: float = 0.5
    dominant: str = "right"  # "left" | "right"
    rest: str = "sides"  # "sides" | "front"
    drift: float = 0.1
    segments: bool = False

    @classmethod
    def sample(cls, rng: np.random.Generator) -> Style:
        """Independent controls, Beta(1.1, 1.1) (nearly uniform, the full range covered),
        piecewise over the utterance (`segments`)."""
        c = {k: float(np.round(rng.beta(1.1, 1.1), 4)) for k in CONTROLS}
        return cls(**c, dominant="right" if rng.random() < 0.7 else "left",
                   rest="sides" if rng.random() < 0.6 else "front", drift=0.05, segments=True)

    def to_dict(self) -> dict:
        return asdict(self)


SEGMENT_S = (2.5, 6.0)  # duration range of one style segment (s)
TRANSITION_S = 0.5  # minimum-jerk blend between two segments' values (s)


def piecewise(bounds, values, t) -> np.ndarray:
    """values[0] before bounds[0], values[i] after bounds[i - 1], blended over TRANSITION_S."""
    t = np.asarray(t, dtype=np.float64)
    out = np.full(t.shape, float(values[0]))
    for i, tb in enumerate(bounds):
        out = out + (values[i + 1] - values[i]) * min_jerk((t - tb + TRANSITION_S / 2) / TRANSITION_S)
    return out


class StyleCurves:
    """Style control values over time, clipped to [0, 1]: a piecewise-constant value (one
    segment holding the style's value, or with `style.segments` new Beta(1.1, 1.1) values every
    2.5-6 s, blended over 0.5 s) + drift * sin(2 pi t / P + phase)."""

    def __init__(self, style: Style, rng: np.random.Generator, horizon: float = 120.0) -> None:
        self.style = style
        self.period = {k: rng.uniform(5.0, 12.0) for k in CONTROLS}
        self.phase = {k: rng.uniform(0, 2 * np.pi) for k in CONTROLS}
        self.bounds: dict[str, np.ndarray] = {}
        self.values: dict[str, np.ndarray] = {}
        for k in CONTROLS:
            b, v = [], [getattr(style, k)]
            if style.segments:
                t = rng.uniform(*SEGMENT_S) * rng.uniform(0.3, 1.0)  # first boundary: any phase
                while t < horizon:
                    b.append(t)
                    v.append(float(rng.beta(1.1, 1.1)))
                    t += rng.uniform(*SEGMENT_S)
            self.bounds[k], self.values[k] = np.asarray(b), np.asarray(v)

    def base(self, name: str, t):
        """The piecewise value (no drift) at times t."""
        return piecewise(self.bounds[name], self.values[name], t)

    def __call__(self, name: str, t):
        wave = np.sin(2 * np.pi * np.asarray(t) / self.period[name] + self.phase[name])
        v = self.base(name, t) + self.style.drift * wave
        return np.clip(v, 0.0, 1.0)

    def mean(self, name: str, duration: float) -> float:
        """Time mean of the control over [0, duration] (what an utterance 'requested')."""
        return float(np.mean(self(name, np.linspace(0.0, duration, max(2, int(duration * 20))))))


def hold_position(side: int, height: float, radius: float) -> np.ndarray:
    """Chest-frame (cm) centre of the gesture space of one hand (side +1 left, -1 right)."""
    # height 0: in front of the belly (hips + 7 cm); 1: at shoulder level, elbow well bent
    return np.array([side * (7.0 + 26.0 * radius), -22.0 + 34.0 * height, 27.0 + 4.0 * radius - 3.0 * height])


def rest_position(side: int, rest: str) -> np.ndarray:
    if rest == "front":  # hands loosely together in front of the lower belly
        return np.array([side * 6.0, -30.0, 19.0])
    return np.array([side * 20.0, -35.0, 6.0])  # arms hanging at the sides


@dataclass
class Plan:
    """Everything the assembler needs, as functions of time or keyframes."""

    hands: dict[int, Keyframes]  # side -> chest-frame wrist targets
    rest: dict[int, np.ndarray]
    nod_times: list[float]
    nod_amps: list[float]
    breath: Keyframes  # 1-D, 0 (exhaled) .. 1 (inhaled)
    beats: list[dict] = field(default_factory=list)
    phrases: list[dict] = field(default_factory=list)
    curves: StyleCurves | None = None


def mirror_correlation(symmetry):
    """Symmetry control (0..1) -> the cosine between one hand's stroke direction and the
    mirrored other's: -0.5 (partly opposed) .. 1 (mirror images); 0 at symmetry 1/3."""
    return 1.5 * np.asarray(symmetry, dtype=np.float64) - 0.5


def speed_beats(cands: list[tuple[float, float]], curves: StyleCurves) -> list[tuple[float, float]]:
    """Beat candidates kept at the speed control of their time: at speed 0 strength >= 0.55
    and >= 0.8 s apart, at speed 1 strength >= 0.2 and >= 0.35 s apart."""
    kept: list[tuple[float, float]] = []
    for t, st in cands:
        sp = float(curves("speed", t))
        if st >= 0.55 - 0.35 * sp and (not kept or t - kept[-1][0] >= 0.8 - 0.45 * sp):
            kept.append((t, st))
    return kept


def _merge(segs: list[tuple[float, float]], gap: float) -> list[list[float]]:
    out: list[list[float]] = []
    for s, e in segs:
        if out and s - out[-1][1] < gap:
            out[-1][1] = e
        else:
            out.append([s, e])
    return out


def make_plan(pros: Prosody, style: Style, curves: StyleCurves, rng: np.random.Generator,
              events: Events | None = None) -> Plan:
    """Plan the gestures of one utterance (see module docstring)."""
    sides = (1, -1)
    dom = 1 if style.dominant == "left" else -1
    rest = {s: rest_position(s, style.rest) for s in sides}
    hands = {s: Keyframes(rest[s], v_max=V_MAX) for s in sides}
    up = {s: False for s in sides}
    last_end = {s: 0.0 for s in sides}
    cands = speed_beats(beat_candidates(pros, min_gap=0.3, threshold=0.2), curves)
    phrases = _merge(segments(pros), gap=0.3)
    plan = Plan(hands, rest, [], [], Keyframes(np.array([0.3]), min_dur=0.1), curves=curves)

    def retract(s: int, t0: float, t_need: float) -> None:
        """Hand s finished its phrase at t0 and is next needed at t_need."""
        gap = t_need - t0
        sp = float(curves("speed", t0))
        r_dur = 0.8 - 0.25 * sp
        if gap > r_dur + 0.8:  # hold briefly, retract, rest, then prepare again
            hands[s].move(t0 + 0.25, t0 + 0.25 + r_dur, rest[s])
            up[s] = False
        elif gap > 0.5:  # partial retraction: sink and pull in a little
            cur = hands[s].current
            hands[s].move(t0 + 0.1, t0 + 0.1 + min(0.5, gap - 0.3), cur + np.array([-s * 3.0, -7.0, -3.0]))

    for _pi, (p0, p1) in enumerate(phrases):
        beats = [c for c in cands if p0 - 0.05 <= c[0] <= p1]
        if not beats and p1 - p0 > 0.5 and rng.random() < 0.4 + 0.5 * float(curves("speed", p0)):
            a, b = int(p0 * pros.rate), int(p1 * pros.rate)
            k = a + int(np.argmax(pros.prominence[a:b]))
            beats = [(float(pros.times[k]), 0.6)]
        # both hands gesture with the same amplitudes (so symmetry never changes the speed);
        # the other hand's stroke direction is the mirrored one's at cosine mirror_correlation
        active = [dom, -dom]
        plan.phrases.append({"start": round(p0, 3), "end": round(p1, 3), "beats": len(beats),
                             "hands": "both"})
        for b_t, b_s in beats:  # nods on prominent syllables, gestured or not
            if b_s > 0.7 or rng.random() < 0.5:
                plan.nod_times.append(b_t - 0.03)
                plan.nod_amps.append(2.0 + 3.0 * min(b_s, 1.5) / 1.5)
        if not beats:
            continue
        # per-phrase shape: stroke direction and a small offset of the gesture space
        lateral = rng.random() < 0.25
        jit = rng.normal(0, 2.5, 3)
        dir_l = np.array([rng.uniform(-0.2, 0.5), -1.0, rng.uniform(-0.1, 0.5)])
        if lateral:
            dir_l = np.array([1.0, -0.35, rng.uniform(0.0, 0.4)])
        dir_l /= np.linalg.norm(dir_l)
        perp = rng.normal(0, 1, 3)
        perp -= perp.dot(dir_l) * dir_l
        perp /= max(np.linalg.norm(perp), 1e-9)
        t_first = beats[0][0] - 0.05
        for s in sides:
            if s not in active and up[s]:
                retract(s, last_end[s], t_first + 10.0)
        for s in active:
            sp = float(curves("speed", t_first))
            prep = 0.6 - 0.2 * sp
            if up[s]:
                retract(s, last_end[s], t_first - 0.3 - prep)
            first = True
            for i, (b_t, b_s) in enumerate(beats):
                # beat: slow lift (0.3 s), fast stroke to the apex on the onset, slower recoil
                ta = b_t - 0.01
                sp = float(curves("speed", ta))
                stroke = 0.26 - 0.12 * sp
                amp = (3.0 + 24.0 * sp) * (0.6 + 0.5 * min(b_s, 1.5))
                d_l = dir_l
                if s != dom:
                    c = float(mirror_correlation(curves("symmetry", ta)))
                    d_l = c * dir_l + np.sqrt(max(0.0, 1.0 - c * c)) * perp
                d = d_l * np.array([s, 1.0, 1.0])
                hold = hold_position(s, float(curves("height", ta)), float(curves("radius", ta)))
                hold = hold + jit * np.array([s, 1.0, 1.0]) + rng.normal(0, 1.0, 3)
                pre, apex = hold - 0.4 * amp * d, hold + 0.6 * amp * d
                if first:  # preparation: rest (or the previous hold) -> the lifted pre-stroke pose
                    if not up[s] and (ta - stroke - prep < 0.05 or ta < p0 + 0.25):
                        continue  # the first stroke of a phrase comes after its first syllable
                    hands[s].move(ta - stroke - prep, ta - stroke, pre)
                    first = False
                else:
                    hands[s].move(ta - stroke - 0.3, ta - stroke, pre)  # (shortened if need be)
                if hands[s].move(ta - stroke, ta, apex) and s == active[0]:
                    plan.beats.append({"t": round(ta, 3), "strength": round(b_s, 3), "amp_cm": round(amp, 2)})
                # recoil to the hold, cut short when the next beat's lift must start
                rec_end = ta + 0.04 + (0.5 - 0.15 * sp)
                if i + 1 < len(beats):
                    rec_end = min(rec_end, beats[i + 1][0] - 0.01 - (0.26 - 0.12 * sp) - 0.2)
                hands[s].move(ta + 0.04, rec_end, hold)
            if first:
                continue
            up[s] = True
            last_end[s] = max(p1, hands[s].end_time)
    for s in sides:
        if up[s]:
            retract(s, last_end[s], pros.duration + 10.0)

    # breathing: inhale over each breath (annotated, else the pauses before speech), exhale slowly
    br = plan.breath
    spans = list(events.breaths) if events is not None and events.breaths else [
        (max(0.0, p0 - 0.45), p0) for p0, _ in phrases if p0 > 0.3]
    for s, e in sorted(spans):
        e = max(e, s + 0.3)
        br.move(s, e, np.array([1.0]))
        br.move(e + 0.1, e + 0.1 + 2.5, np.array([0.0]))
    return plan


def activity(plan: Plan, t: np.ndarray) -> tuple[dict[int, np.ndarray], dict[int, np.ndarray]]:
    """Per side: chest-frame wrist targets (N, 3) and 'upness' (N,) in [0, 1]."""
    pos, upn = {}, {}
    for s, kf in plan.hands.items():
        pos[s] = kf(t)
        upn[s] = np.clip(np.linalg.norm(pos[s] - plan.rest[s], axis=-1) / 20.0, 0.0, 1.0)
    return pos, upn


def nods(plan: Plan, t: np.ndarray) -> np.ndarray:
    """Head pitch (degrees, positive = down) of the nods, (N,)."""
    return np.clip(bumps(t, plan.nod_times, plan.nod_amps, rise=0.12, fall=0.35), 0.0, 9.0)


def hand_noise(rng: np.random.Generator) -> SmoothNoise:
    return SmoothNoise(rng, 6, 0.1, 0.5)
