"""The style calibration map (gesture/calibration.py): fitting helpers, validation, and that
GestureModel feeds the mapped quantile to the model for given controls only (quantile,
physical and curve paths alike) while unstyled output stays identical."""

import numpy as np
import pytest

from text2behaviour.core.errors import ArtifactError, ConfigError
from text2behaviour.gesture.calibration import StyleCalibration, invert_response, isotonic
from text2behaviour.gesture.inference import GestureModel
from text2behaviour.gesture.meta import GestureMeta


def test_isotonic_pools_violators():
    assert np.allclose(isotonic([0.1, 0.3, 0.2, 0.4]), [0.1, 0.25, 0.25, 0.4])
    assert np.allclose(isotonic([0.5, 0.4, 0.3]), [0.4, 0.4, 0.4])
    y = np.array([0.0, 1.0, 2.0])
    assert np.array_equal(isotonic(y), y)


def test_invert_response_undoes_a_compressed_response():
    u = np.array([0.0, 0.25, 0.5, 0.75, 1.0])
    r = 0.3 + 0.4 * u  # realises 0.3 .. 0.7 for inputs 0 .. 1
    levels = np.array([0.0, 0.3, 0.4, 0.5, 0.6, 0.7, 1.0])
    m = invert_response(u, r, levels)
    assert np.allclose(m, [0.0, 0.0, 0.25, 0.5, 0.75, 1.0, 1.0])  # beyond the reach: the grid's ends
    assert np.allclose(0.3 + 0.4 * m[1:-1], levels[1:-1])
    # a non-monotone measurement is pooled first, and the map is non-decreasing
    m2 = invert_response(u, np.array([0.3, 0.5, 0.4, 0.6, 0.7]), np.array([0.0, 0.45, 0.5, 1.0]))
    # pooled to 0.3 / 0.45 / 0.45 / 0.6 / 0.7: 0.45 is the flat stretch's middle, 0.5 between u 0.5 and 0.75
    assert np.allclose(m2, [0.0, 0.375, 0.5 + 0.25 / 3, 1.0])


def test_calibration_validation_and_roundtrip():
    cal = StyleCalibration(["height"], [0.0, 0.5, 1.0], [[-0.2, 0.4, 1.3]], {"command": "x"})
    back = StyleCalibration.from_dict(cal.to_dict())
    assert np.array_equal(back.inputs, cal.inputs) and back.info == {"command": "x"}
    assert cal.apply("height", 0.25) == pytest.approx(0.1)
    assert cal.apply("speed", 0.25) == 0.25  # not covered: unchanged
    with pytest.raises(ArtifactError, match="non-decreasing"):
        StyleCalibration(["height"], [0.0, 1.0], [[0.6, 0.4]])
    with pytest.raises(ArtifactError, match="within"):
        StyleCalibration(["height"], [0.0, 1.0], [[0.0, 4.5]])
    with pytest.raises(ArtifactError, match="from 0 to 1"):
        StyleCalibration(["height"], [0.1, 1.0], [[0.0, 1.0]])
    with pytest.raises(ConfigError, match="style calibration: missing field.*levels, inputs"):
        StyleCalibration.from_dict({"names": ["height"]})
    with pytest.raises(ConfigError, match="unknown config key"):
        StyleCalibration.from_dict({**cal.to_dict(), "extra": 1})


def _with_map(gm: GestureModel, cal: StyleCalibration | None) -> GestureModel:
    meta = dict(gm.meta)
    if cal is not None:
        meta["style_calibration"] = cal.to_dict()
    return GestureModel(gm.model, GestureMeta.from_dict(meta).to_dict())


def _wav(seconds: float, sr: int) -> np.ndarray:
    t = np.arange(int(seconds * sr)) / sr
    return (0.3 * np.sin(2 * np.pi * 150 * t) * (np.sin(2 * np.pi * 3 * t) > 0)).astype(np.float32)


def test_the_map_steers_given_controls_only(gm):
    cal = StyleCalibration(["height", "speed"], [0.0, 0.5, 1.0], [[-0.3, 0.2, 1.4], [0.0, 0.7, 1.0]])
    mapped = _with_map(gm, cal)
    assert mapped.calibration is not None and gm.calibration is None
    wav, n = _wav(1.0, 16000), 20
    # unstyled: identical with and without a map (the shipped-outputs fixture relies on it)
    assert np.array_equal(mapped.sample(wav, 16000, seed=3), gm.sample(wav, 16000, seed=3))
    # a given control: the model is fed the mapped quantile (identity model for comparison)
    got = mapped.sample(wav, 16000, seed=3, style={"height": 0.3, "speed": 0.5})
    want = gm._style_inputs(n, None, "quantile", {"height": np.full(n, 0.0), "speed": np.full(n, 0.7)})
    assert np.allclose(mapped._style_inputs(n, {"height": 0.3, "speed": 0.5}, "quantile", None), want)
    assert np.allclose(want[0], [-1.0, 0.4, 0.0, 0.0])
    assert not np.array_equal(got, gm.sample(wav, 16000, seed=3, style={"height": 0.3, "speed": 0.5}))
    # beyond 0..1 on the model side (extrapolation) but requests still in 0..1
    assert mapped._style_inputs(1, {"height": 1.0}, "quantile", None)[0, 0] == pytest.approx(1.8)
    # physical values (identity table: value == quantile) and curves go through the same map
    assert np.allclose(mapped._style_inputs(n, {"height": 0.3}, "physical", None), want * [1, 0, 1, 1])
    curve = mapped._style_inputs(n, None, "quantile", {"height": np.linspace(0, 1, n)})
    assert np.allclose(curve[:, 0], 2 * np.interp(np.linspace(0, 1, n), [0, 0.5, 1], [-0.3, 0.2, 1.4]) - 1)
    # clamping reports the clamped physical value, the map applies after it
    used, clamped = mapped.clamp_style({"height": 7.0}, "physical")
    assert used == {"height": 1.0} and clamped == {"height": 7.0}


def test_a_bad_map_in_an_artifact_is_an_artifact_error(gm):
    meta = dict(gm.meta)
    meta["style_calibration"] = {"names": ["size"], "levels": [0.0, 1.0], "inputs": [[0.0, 1.0]]}
    with pytest.raises(ArtifactError, match="unknown style 'size'"):
        GestureModel(gm.model, meta)
    meta["style_calibration"] = {"names": ["height"], "levels": [0.0, 1.0], "inputs": [[1.0, 0.0]]}
    with pytest.raises(ArtifactError, match="non-decreasing"):
        GestureModel(gm.model, meta)


def test_synthesizer_passes_smoothing_to_the_sampler(gm):
    from text2behaviour.pipeline.options import SynthesisOptions
    from text2behaviour.pipeline.synthesizer import Synthesizer

    s, wav = Synthesizer(gesture=gm), _wav(1.0, 16000)
    for sigma in (0.0, 2.0):
        got = s.gesture(wav, 16000, SynthesisOptions(smoothing=sigma, seed=2, temperature=1.0))
        assert np.array_equal(got, gm.sample(wav, 16000, seed=2, temperature=1.0, smoothing=sigma))
    assert not np.array_equal(s.gesture(wav, 16000, SynthesisOptions(smoothing=0.0, seed=2)),
                              s.gesture(wav, 16000, SynthesisOptions(smoothing=2.0, seed=2)))


def test_compose_map_lowers_the_temperature_only_where_the_default_cannot_reach():
    from text2behaviour.gesture.calibration import compose_map

    u = np.array([0.0, 0.5, 1.0])
    # at the default temperature the clean points realise 0.3 .. 0.7; at factor 0.8 (clean up to
    # u 2) the motion is calmer, 0.2 .. 0.9 over u 0 .. 2
    curves = [(0.8, np.array([0.0, 1.0, 2.0]), np.array([0.2, 0.5, 0.9])), (1.0, u, 0.3 + 0.4 * u)]
    levels = np.array([0.0, 0.3, 0.5, 0.7, 0.8, 1.0])
    inputs, factor = compose_map(curves, levels)
    assert factor.tolist() == [0.8, 1.0, 1.0, 1.0, 0.8, 0.8]  # covered by the default: factor 1
    assert np.allclose(inputs, [0.0, 0.0, 0.5, 1.0, 1.75, 2.0])  # 0.8 inverted on the 0.8 curve: u 1.75
    # a calmer curve needing *more* input for the same level: the map steps back at the switch
    low = [(0.5, np.array([0.0, 1.0]), np.array([0.0, 0.2])), (1.0, u, 0.3 + 0.4 * u)]
    inputs, factor = compose_map(low, np.array([0.1, 0.3, 0.5]))
    assert factor.tolist() == [0.5, 1.0, 1.0] and np.allclose(inputs, [0.5, 0.0, 0.5])
    StyleCalibration(["speed"], [0.0, 0.5, 1.0], [inputs], temperature=[factor])  # valid with factors
    # a level in a gap between two clean ranges takes the nearer one's end (0.28: factor 1's 0.3)
    gap = [(1.0, np.array([0.0, 1.0]), np.array([0.3, 0.95])), (0.5, np.array([0.0, 1.0]), np.array([0.0, 0.2]))]
    inputs, factor = compose_map(gap, np.array([0.22, 0.28]))
    assert factor.tolist() == [0.5, 1.0] and np.allclose(inputs, [1.0, 0.0])
    with pytest.raises(ValueError, match="no measured points"):
        compose_map([(1.0, np.array([]), np.array([]))], levels)


def test_temperature_factors_validate_and_roundtrip():
    cal = StyleCalibration(["speed"], [0.0, 1.0], [[0.0, 1.5]], temperature=[[1.0, 0.5]])
    back = StyleCalibration.from_dict(cal.to_dict())
    assert np.array_equal(back.temperature, cal.temperature)
    # at a level its factor, between levels the smaller neighbour's (never interpolated hotter)
    assert cal.temperature_factor("speed", 0.0) == 1.0 and cal.temperature_factor("speed", 1.0) == 0.5
    assert cal.temperature_factor("speed", 0.5) == 0.5
    lv = np.linspace(0, 1, 21)  # 0.3 is not exactly lv[6] (0.30000000000000004): still "at the level"
    fine = StyleCalibration(["speed"], lv, [np.linspace(0, 1, 21)], temperature=[np.where(lv < 0.29, 0.5, 1.0)])
    assert fine.temperature_factor("speed", 0.3) == 1.0 and fine.temperature_factor("speed", 0.27) == 0.5
    # the input in a gap between two factors is the cooler level's, so (input, factor) was measured
    gap = StyleCalibration(["speed"], [0.0, 0.5, 1.0], [[0.0, 0.5, 2.0]], temperature=[[1.0, 1.0, 0.5]])
    assert gap.apply("speed", 0.75) == 2.0 and gap.temperature_factor("speed", 0.75) == 0.5
    assert gap.apply("speed", 0.25) == pytest.approx(0.25) and gap.temperature_factor("speed", 0.25) == 1.0
    assert gap.apply("speed", 0.5) == 0.5 and gap.apply("speed", 1.0) == 2.0
    assert cal.temperature_factor("height", 0.5) == 1.0  # not covered
    assert StyleCalibration(["speed"], [0.0, 1.0], [[0.0, 1.0]]).temperature_factor("speed", 0.9) == 1.0
    old = {k: v for k, v in StyleCalibration(["speed"], [0.0, 1.0], [[0.0, 1.0]]).to_dict().items()
           if k != "temperature"}  # a map written before temperature factors existed
    assert StyleCalibration.from_dict(old).temperature is None
    with pytest.raises(ArtifactError, match=r"\(0, 1\]"):
        StyleCalibration(["speed"], [0.0, 1.0], [[0.0, 1.0]], temperature=[[1.0, 0.0]])
    with pytest.raises(ArtifactError, match="non-decreasing"):  # without factors the map must not step back
        StyleCalibration(["speed"], [0.0, 0.5, 1.0], [[0.5, 0.0, 0.5]])
    with pytest.raises(ArtifactError, match="non-decreasing"):  # nor where its factor stays the same
        StyleCalibration(["speed"], [0.0, 1.0], [[1.0, 0.0]], temperature=[[0.5, 0.5]])
    with pytest.raises(ArtifactError, match="temperature must be numbers"):
        StyleCalibration(["speed"], [0.0, 1.0], [[0.0, 1.0]], temperature=[["a", 1.0]])
    assert "temperature" not in StyleCalibration(["speed"], [0.0, 1.0], [[0.0, 1.0]]).to_dict()
    with pytest.raises(ArtifactError, match="temperature has shape"):
        StyleCalibration(["speed"], [0.0, 1.0], [[0.0, 1.0]], temperature=[[1.0]])


def test_the_map_lowers_the_temperature_for_the_frames_that_ask_for_it(gm):
    from text2behaviour.gesture.stream import MotionStream

    cal = StyleCalibration(["height", "speed"], [0.0, 0.5, 1.0], [[0.0, 0.5, 1.0], [0.0, 0.5, 1.0]],
                           temperature=[[0.5, 1.0, 1.0], [1.0, 1.0, 0.6]])
    mapped, wav, n = _with_map(gm, cal), _wav(1.0, 16000), 20
    # unstyled and factor-1 requests: exactly the map-free sampling
    assert np.array_equal(mapped.sample(wav, 16000, seed=3), gm.sample(wav, 16000, seed=3))
    assert np.array_equal(mapped.sample(wav, 16000, seed=3, style={"height": 0.7}),
                          gm.sample(wav, 16000, seed=3, style={"height": 0.7}))
    # speed 1.0 -> factor 0.6; with height 0.0 (factor 0.5) as well, the smaller one (equal up to
    # float32 rounding of e x T x f against e x (T f); the unscaled sample differs by O(0.1))
    for style, t in (({"speed": 1.0}, 0.6), ({"speed": 1.0, "height": 0.0}, 0.5)):
        got = mapped.sample(wav, 16000, seed=3, temperature=1.0, style=style)
        assert np.abs(got - gm.sample(wav, 16000, seed=3, temperature=t, style=style)).max() < 1e-5
        assert np.abs(got - gm.sample(wav, 16000, seed=3, temperature=1.0, style=style)).max() > 1e-2
    # a curve: one factor per frame (frames asking for speed 1 are calmer, the others untouched)
    curve = {"speed": np.r_[np.full(10, 0.5), np.full(10, 1.0)]}
    st, factor = mapped._style_plan(n, None, "quantile", curve)
    assert factor.tolist() == [1.0] * 10 + [0.6] * 10
    # the stream applies the same factor, and a new style's factor from the next frame on
    ms = MotionStream(mapped, 16000, seed=3, temperature=1.0, style={"speed": 1.0})
    ms.add_audio(wav)
    streamed = ms.generate(final=True)
    offline = mapped.sample(wav, 16000, seed=3, temperature=1.0, style={"speed": 1.0}, smoothing=0)[0]
    assert np.abs(streamed - offline).max() < 1e-4
    ms2 = MotionStream(mapped, 16000, seed=3, temperature=1.0, style={"speed": 1.0})
    ms2.add_audio(wav[:12800])
    first = ms2.generate()
    k = len(first)
    ms2.set_style({"speed": 0.5})
    ms2.add_audio(wav[12800:])
    streamed = np.concatenate([first, ms2.generate(final=True)])
    step = {"speed": np.r_[np.full(k, 1.0), np.full(n - k, 0.5)]}  # the same change as a style curve
    want = mapped.sample(wav, 16000, seed=3, temperature=1.0, style_curve=step, smoothing=0)[0]
    assert 0 < k < n and np.abs(streamed - want).max() < 1e-4
    # the curve's samples: frames before the step at 0.6x the temperature, after it at 1x
    plain = gm.sample(wav, 16000, seed=3, temperature=1.0, style_curve=step, smoothing=0)[0]
    calm = gm.sample(wav, 16000, seed=3, temperature=0.6, style_curve=step, smoothing=0)[0]
    assert np.abs(want[0] - calm[0]).max() < 1e-5 and np.abs(want[0] - plain[0]).max() > 1e-3
    # a control given both as a style and in a curve: the curve's values decide the factor too
    assert mapped._style_plan(n, {"speed": 1.0}, "quantile", {"speed": np.full(n, 0.5)})[1] is None


def test_the_output_json_records_the_temperature_factor(gm):
    from text2behaviour.pipeline.options import SynthesisOptions

    cal = StyleCalibration(["speed"], [0.0, 0.5, 1.0], [[0.0, 0.5, 1.0]], temperature=[[1.0, 1.0, 0.6]])
    mapped = _with_map(gm, cal)
    assert mapped.temperature_factor({"speed": 1.0}) == pytest.approx(0.6)
    assert SynthesisOptions(style={"speed": 1.0}).style_record(mapped)["temperature_factor"] == pytest.approx(0.6)
    for o, g in ((SynthesisOptions(style={"speed": 0.5}), mapped), (SynthesisOptions(style={"speed": 1.0}), gm),
                 (SynthesisOptions(), mapped), (SynthesisOptions(style={"speed": 1.0}), None)):
        assert "temperature_factor" not in o.style_record(g)  # factor 1, no map, no style, no model
