"""Speech timing (gesture/timing.py): the speech's activity moving a style control over time, in
offline sampling, in a stream, and in the metadata."""

import copy

import numpy as np
import pytest

from text2behaviour.core.errors import ArtifactError, InputError
from text2behaviour.gesture.meta import GestureMeta
from text2behaviour.gesture.stream import MotionStream
from text2behaviour.gesture.timing import SpeechTiming, TimingStream, frame_db, frame_voicing, speech_activity

SR, FPS = 16000, 20.0


def _tone(seconds, level_db, sr=SR, f=220.0):
    t = np.arange(int(round(seconds * sr))) / sr
    return (10 ** (level_db / 20) * np.sqrt(2) * np.sin(2 * np.pi * f * t)).astype(np.float32)


def _talk(sr=SR):
    """1 s of speech-level tone, 1 s of digital silence, 1 s of tone: frames 0-19, 20-39, 40-59."""
    return np.concatenate([_tone(1, -20, sr), np.zeros(sr, np.float32), _tone(1, -20, sr)])


def test_frame_levels_and_activity():
    wav = _talk()
    db = frame_db(wav, SR, FPS, 60)
    assert np.allclose(db[:20], -20, atol=0.1) and np.all(db[20:40] < -100)
    a = speech_activity(wav, SR, FPS, 62)  # past the audio: silence
    assert a[:20].all() and not a[20:40].any() and a[40:60].all() and not a[60:].any()
    # quiet sound: 40 dB under the loudest so far is not speech, 20 dB under is; never under -60 dBFS
    quiet = np.concatenate([_tone(1, -20), _tone(1, -60), _tone(1, -40)])
    a = speech_activity(quiet, SR, FPS, 60)
    assert a[:20].all() and not a[20:40].any() and a[40:60].all()
    assert not speech_activity(_tone(1, -65), SR, FPS, 20).any()
    # the loudest frame *so far*: a later louder passage does not change earlier frames
    assert np.array_equal(speech_activity(quiet[:SR], SR, FPS, 20), a[:20])


def _voice(seconds, level_db, sr=SR, f0=120.0):
    """A voiced sound: a pulse-train-like sum of harmonics of f0 up to 4 kHz."""
    t = np.arange(int(round(seconds * sr))) / sr
    x = sum(np.sin(2 * np.pi * k * f0 * t) / k for k in range(1, int(4000 / f0)))
    return (10 ** (level_db / 20) * x / np.sqrt(np.mean(x * x))).astype(np.float32)


def _breathy(sr=SR):
    """1 s of voice, 0.6 s of breath-like noise 15 dB under it, 1 s of voice: frames 0-19, 20-31, 32-51."""
    noise = np.random.default_rng(0).standard_normal(int(0.6 * sr)) * 10 ** (-35 / 20)
    return np.concatenate([_voice(1, -20, sr), noise.astype(np.float32), _voice(1, -20, sr)])


@pytest.mark.parametrize("sr", [16000, 22050, 44100])
def test_voicing_tells_a_voice_from_a_breath(sr):
    wav = _breathy(sr)
    v = frame_voicing(wav, sr, FPS, 55)
    assert v[1:19].min() > 0.8 and v[21:31].max() < 0.4 and np.all(v[52:] == 0)  # (past the audio: 0)
    loud = speech_activity(wav, sr, FPS, 52)
    assert loud.all()  # by loudness alone the breath is speech
    a = speech_activity(wav, sr, FPS, 52, voicing=0.5, voicing_frames=2)
    assert a[:22].all() and not a[22:30].any() and a[30:].all()  # within 2 frames of the voice: speech
    # a frame's voicing never depends on later audio (the stream's reach counts voicing_frames only)
    assert np.array_equal(frame_voicing(wav[: len(wav) // 2], sr, FPS, 25), v[:25])
    # frames shorter than two periods of 65 Hz look back, not ahead
    v60 = frame_voicing(wav, sr, 60.0, 150)
    assert v60[10:55].min() > 0.8 and v60[66:90].max() < 0.4


def test_offsets_lead_gain_and_center():
    wav = _talk()
    t = SpeechTiming(gain=1.0, center=0.5, lead=3, sigma=0.0)
    off = t.offsets(wav, SR, FPS, 60)
    a = speech_activity(wav, SR, FPS, 60)
    assert np.allclose(off[:-3], a[3:] - 0.5)  # `lead` frames ahead
    assert off[16] == 0.5 and off[17] == -0.5  # the pause starts 3 frames early
    assert np.allclose(SpeechTiming(gain=2.0, center=0.2, lead=3, sigma=0.0).offsets(wav, SR, FPS, 60),
                       2.0 * (off + 0.5 - 0.2))
    assert np.all(t.offsets(wav, SR, FPS, 60, gain=0.0) == 0)
    smooth = SpeechTiming(gain=1.0, center=0.5, lead=0, sigma=2.0).offsets(wav, SR, FPS, 60)
    assert smooth[10] == pytest.approx(0.5) and smooth[30] == pytest.approx(-0.5)
    assert -0.5 < smooth[20] < 0.5 and np.all(np.diff(smooth[15:25]) <= 1e-12)  # a ramp, not a step
    assert t.reach == 3 and SpeechTiming(lead=2, sigma=3.0).reach == 14
    assert SpeechTiming(lead=2, sigma=3.0, voicing=0.5, voicing_frames=2).reach == 16


@pytest.mark.parametrize("bad", [dict(gain=-1.0), dict(center=1.5), dict(lead=-1), dict(sigma=float("nan")),
                                 dict(floor_db=0.0), dict(lead=1.5), dict(voicing=1.0), dict(voicing=-0.1),
                                 dict(voicing_frames=-1), dict(voicing_frames=0.5)])
def test_bad_timing_values_are_artifact_errors(bad):
    with pytest.raises(ArtifactError, match="speech timing"):
        SpeechTiming(**bad)


def test_metadata_round_trip_and_validation(gm):
    meta = copy.deepcopy(gm.meta)
    meta["speech_timing"] = SpeechTiming(gain=1.2, center=0.7).to_dict()
    parts = GestureMeta.from_dict(meta).parts()
    assert parts.timing.gain == 1.2 and parts.timing.center == 0.7
    assert GestureMeta.from_dict(gm.meta).parts().timing is None  # older artifacts: none
    meta["speech_timing"]["control"] = "loudness"
    with pytest.raises(ArtifactError, match="unknown style 'loudness'"):
        GestureMeta.from_dict(meta).parts()


def _timed(gm, **kw):
    g = copy.copy(gm)
    g.timing = SpeechTiming(**{"gain": 1.5, "center": 0.6, "lead": 1, "sigma": 1.0, **kw})
    return g


def test_the_speed_input_follows_the_speech(gm):
    g = _timed(gm)
    wav = _talk()
    off = g.timing_offsets(wav, SR, 60)
    st, _ = g._style_plan(60, None, "quantile", None, off)
    k = g.style_names.index("speed")
    assert np.allclose(st[:, k], 2 * np.clip(0.5 + off, 0, 1) - 1)  # no map: the request is the input
    assert st[5, k] > 0.5 and st[30, k] < -0.5  # fast in speech, slow in the pause
    others = [i for i in range(len(g.style_names)) if i != k]
    assert np.all(st[:, others] == 0)  # the other controls stay neutral
    # the user's level is the centre it moves about
    st2, _ = g._style_plan(60, {"speed": 0.8}, "quantile", None, off)
    assert np.allclose(st2[:, k], 2 * np.clip(0.8 + off, 0, 1) - 1)
    # the samples differ where the offsets do, and timing=0 is the model without it
    a = g.sample(wav, SR, seed=2, smoothing=0)[0]
    b = g.sample(wav, SR, seed=2, smoothing=0, timing=0.0)[0]
    assert np.array_equal(b, gm.sample(wav, SR, seed=2, smoothing=0)[0])
    assert np.abs(a - b).max() > 1e-3
    with pytest.raises(InputError, match="speech timing gain"):
        g.sample(wav, SR, timing=-1.0)


@pytest.mark.parametrize("cuts,voicing", [([9000, 20000, 41000], 0.0), ([100, 30000], 0.0),
                                         ([9000, 20000, 41000], 0.5), ([7777, 17001, 30000], 0.5)])
def test_stream_equals_offline_sampling_with_timing(gm, cuts, voicing):
    g = _timed(gm, voicing=voicing, lead=0 if voicing else 1)  # (reach 6 with voicing: the tiny model's window)
    wav = _talk() if voicing == 0 else _breathy()
    if voicing:  # the breath is what the voicing changes
        assert np.abs(g.timing_offsets(wav, SR, 52) - _timed(gm, lead=0).timing_offsets(wav, SR, 52)).max() > 0.5
    offline = g.sample(wav, SR, seed=5, temperature=0.8, style={"height": 0.7}, smoothing=0)[0]
    ms = MotionStream(g, SR, seed=5, temperature=0.8, style={"height": 0.7})
    parts = []
    for a, b in zip([0, *cuts], [*cuts, len(wav)], strict=True):
        ms.add_audio(wav[a:b])
        parts.append(ms.generate())
    parts.append(ms.generate(final=True))
    streamed = np.concatenate(parts)
    assert streamed.shape == offline.shape
    assert np.abs(streamed - offline).max() < 1e-4
    off = MotionStream(g, SR, seed=5, temperature=0.8, style={"height": 0.7}, timing=0.0)
    off.add_audio(wav)
    assert np.abs(off.generate(final=True) - offline).max() > 1e-3


@pytest.mark.parametrize("sr", [16000, 22050, 44100])
@pytest.mark.parametrize("kw", [{"voicing": 0.5, "lead": 0, "sigma": 3.0}, {"voicing": 0.0, "lead": 2, "sigma": 2.0},
                                {"voicing": 0.4, "voicing_frames": 0, "lead": 1, "sigma": 0.0}])
def test_a_timing_stream_gives_the_whole_takes_offsets_and_lets_the_audio_go(sr, kw):
    wav = np.concatenate([_breathy(sr), _talk(sr), _breathy(sr)])
    st = SpeechTiming(gain=0.8, center=0.6, **kw)
    n = int(round(len(wav) / sr * FPS))
    whole = st.offsets(wav, sr, FPS, n)
    ts = TimingStream(st, sr, FPS)
    cuts = [*sorted(np.random.default_rng(sr).integers(1, len(wav), 9).tolist()), len(wav)]
    got, done, lowest, prev = [], 0, 0, 0
    for c in cuts:
        final = c == len(wav)
        s = ts.first_sample()
        assert s >= lowest  # never asks again for audio it let go,
        assert s >= prev - 0.3 * sr  # and needs only the last frames' audio (a stream keeps no more)
        lowest, prev = s, c
        ts.update(wav[s:c], s, n if final else None)
        m = ts.analysed
        stop = n if final else max(done, m - st.reach)
        got.append(ts.offsets(done, stop, n if final else m))
        done = stop
    assert np.abs(np.concatenate(got) - whole).max() < 1e-12
    assert np.ptp(whole) > 0.5  # the take's speech and pauses move it
    with pytest.raises(ValueError, match="needs"):
        TimingStream(st, sr, FPS).update(wav[10:], 10)


def test_a_timing_reaching_past_the_look_ahead_cannot_stream(gm):
    with pytest.raises(InputError, match="cannot stream"):
        MotionStream(_timed(gm, lead=2, sigma=3.0), SR)


def test_synthesis_options_and_prompt_items_carry_the_speech_timing():
    from text2behaviour.pipeline.options import SynthesisOptions, item_options

    assert SynthesisOptions().speech_timing is None  # the model's own
    assert SynthesisOptions(speech_timing=0.0).speech_timing == 0.0
    for bad in (-0.5, float("nan"), 99.0):
        with pytest.raises(InputError, match="--speech-timing"):
            SynthesisOptions(speech_timing=bad)
    assert item_options({"speech_timing": "0"}, "line 3") == {"speech_timing": 0.0}
    with pytest.raises(InputError, match="line 3: option 'speech_timing' has a bad value"):
        item_options({"speech_timing": "fast"}, "line 3")
