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
        StyleCalibration(["height"], [0.0, 1.0], [[0.0, 3.5]])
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
