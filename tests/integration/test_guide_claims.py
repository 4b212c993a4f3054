"""What the user guide says a command shows or writes, held to the command itself."""

import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from text2behaviour.cli import app

ROOT = Path(__file__).resolve().parents[2]
GESTURE = ROOT / "text2behaviour" / "assets" / "models" / "gesture-demo.safetensors"
GUIDE = ROOT / "docs" / "USER_GUIDE.md"
runner = CliRunner()


@pytest.mark.skipif(not GESTURE.is_file(), reason="no shipped gesture model in this checkout")
def test_inspect_shows_each_controls_physical_range_units_and_map():
    """`t2b inspect MODEL` (the guide: "shows it"): per control the units and the training range
    that --style-units physical clamps to, and the calibration map the sampling applies."""
    from text2behaviour.gesture.inference import GestureModel
    from text2behaviour.gesture.style import UNITS

    g = GestureModel.from_artifact(GESTURE)
    r = runner.invoke(app, ["inspect", str(GESTURE), "--json"])
    assert r.exit_code == 0, r.output
    controls = {c["name"]: c for c in json.loads(r.output)["style_controls"]}
    assert list(controls) == g.style_names == ["height", "speed", "radius", "symmetry"]
    for name, c in controls.items():
        assert c["units"] == UNITS[name]
        lo, hi = c["physical_range"]
        clamped = g.clamp_style({name: -1e9}, "physical")[0][name], g.clamp_style({name: 1e9}, "physical")[0][name]
        assert (lo, hi) == pytest.approx(clamped, abs=1e-4)  # exactly what a physical request is clamped to
        assert c["physical_at"]["0.5"] == pytest.approx(float(g.quantiles.to_physical(name, 0.5)), abs=1e-4)
        cal = c["calibration"]
        assert cal["levels"] == pytest.approx(g.calibration.levels.tolist(), abs=1e-4)
        for q in ("0.1", "0.5", "0.9"):
            assert cal["input_at"][q] == pytest.approx(float(g.calibration.apply(name, float(q))), abs=1e-4)
            assert cal["temperature_at"][q] == pytest.approx(
                float(g.calibration.temperature_factor(name, float(q))), abs=1e-4)
    # the range is the training data's: the artifact's own quantile table, highest level
    top = float(g.quantiles.to_physical("speed", 1.0))
    assert controls["speed"]["units"].endswith("(cm/s)") and np.isclose(controls["speed"]["physical_range"][1], top,
                                                                         atol=0.01) and 20 < top < 300
    r = runner.invoke(app, ["inspect", str(GESTURE)])
    assert r.exit_code == 0, r.output
    assert "--style-units physical" in r.output
    for name, c in controls.items():
        [line] = [x for x in r.output.splitlines() if x.strip().startswith(name + " ")]
        lo, hi = c["physical_range"]
        assert f"{lo:.3g} .. {hi:.3g} {c['units']}" in line and "u " in line and "temperature x" in line, line


def test_inspect_of_a_damaged_style_table_still_describes_the_rest(tmp_path):
    from text2behaviour.gesture.describe import _style_controls, format_description

    assert _style_controls({"style": {"quantiles": {"names": ["a"], "levels": "x", "values": [[1]]}}}) is None
    assert _style_controls({"style": {"quantiles": [1, 2]}}) is None
    d = {"type": "artifact", "path": "m.safetensors", "kind": "gesture", "name": "m", "size_mb": 1,
         "package_version": "0", "style_controls": None}
    assert "style calibration map: none (identity)" in format_description(d)
    assert "speech timing: none" in format_description(d)  # a damaged or older artifact: no timing
    from text2behaviour.gesture.describe import _timing

    assert _timing({"speech_timing": {"control": "speed", "gain": "1"}}) is None
    assert _timing({"speech_timing": [1]}) is None
    old = {"control": "speed", "gain": 1.4, "lead": 0, "sigma": 3.0, "center": 0.8}  # fitted before the voicing
    assert _timing({"speech_timing": old})["voicing"] == 0.0
    assert _timing({"speech_timing": {**old, "voicing": "x"}}) is None
    line = format_description({**d, "speech_timing": _timing({"speech_timing": {**old, "voicing": 0.5}})})
    assert "gain 1.4, lead 0 frames, smoothing 3 frames, voiced frames only (voicing 0.5)" in line
    assert "voiced" not in format_description({**d, "speech_timing": _timing({"speech_timing": old})})


def test_gesture_help_and_guide_name_the_json():
    r = runner.invoke(app, ["gesture", "--help"])
    assert "NAME.json" in r.output
    row = [x for x in GUIDE.read_text(encoding="utf-8").splitlines() if x.startswith("| `t2b gesture SPEECH.wav")]
    assert row and "`NAME.json`" in row[0]

