"""SynthesisOptions: one validated set of synthesis options for CLI, batch, Synthesizer, outputs."""

import pytest

from text2behaviour.core.errors import InputError
from text2behaviour.gesture.defaults import DEFAULT_SMOOTHING
from text2behaviour.pipeline.options import SynthesisOptions, item_options


@pytest.mark.parametrize("kw, message", [
    ({"breaths": "loud"}, "--breaths must be one of marked, auto, none, got 'loud'"),
    ({"fillers": "x"}, "--fillers must be one of"),
    ({"style_units": "cm"}, "--style-units must be one of quantile, physical"),
    ({"vocoder": "wavenet"}, "--vocoder must be griffinlim, hifigan, vocos or an artifact path"),
    ({"temperature": -0.1}, "--temperature must be a number in 0..5, got -0.1"),
    ({"temperature": 1e30}, "--temperature must be a number in 0..5"),
    ({"smoothing": -1.0}, "--smoothing must be a number in 0..20, got -1.0"),
    ({"smoothing": float("inf")}, "--smoothing must be a number in 0..20"),
    ({"samples": 0}, "--samples must be a whole number in 1..64, got 0"),
    ({"samples": 1.5}, "--samples must be a whole number"),
    ({"seed": -5}, "--seed must be a whole number in 0..4294967295, got -5"),
    ({"seed": 2**64}, "--seed must be a whole number"),
    ({"seed": 2**32 - 1, "samples": 2}, "--seed must be a whole number in 0..4294967294"),
    ({"pace": float("nan")}, "--pace must be a number in 0.25..4, got nan"),
    ({"style": "height=high"}, "not a number"),
    ({"video_size": 481}, "--video-size must be even"),
    ({"video_size": 32}, "--video-size must be a whole number in 64..2160, got 32"),
    ({"video_size": 480.0}, "--video-size must be a whole number"),
])
def test_bad_values_name_the_flag(kw, message):
    with pytest.raises(InputError, match=message.replace("(", r"\(")):
        SynthesisOptions(**kw)


def test_style_string_becomes_a_dict_and_records_are_json_ready(tmp_path):
    (tmp_path / "c.csv").write_text("time,height\n0,0.5\n")
    o = SynthesisOptions(style="height=0.8, speed=0.2", seed=3, samples=2, style_curve=str(tmp_path / "c.csv"))
    assert o.style == {"height": 0.8, "speed": 0.2} and o.seeds == [3, 4]
    assert o.style_record() == {"values": {"height": 0.8, "speed": 0.2}, "units": "quantile",
                                "curve": str(tmp_path / "c.csv")}
    rec = o.to_record()
    assert rec["style_curve"] == str(tmp_path / "c.csv") and rec["samples"] == 2 and rec["video"] is True
    for name in ("griffinlim", "Griffin-Lim", "gl"):  # every spelling of the vocoder is accepted
        assert SynthesisOptions(vocoder=name).griffin_lim


def test_batch_item_options_are_converted_then_validated():
    base = SynthesisOptions(seed=5, vocoder="gl")
    o = base.with_item(item_options({"seed": "4", "pace": "1.5", "style": "radius=0.9"}))
    assert (o.seed, o.pace, o.style, o.vocoder) == (4, 1.5, {"radius": 0.9}, "gl")
    assert base.with_item(item_options({"smoothing": "0"})).smoothing == 0.0 and base.smoothing == DEFAULT_SMOOTHING
    with pytest.raises(InputError, match="item 7: unknown option 'volume'"):
        item_options({"volume": 3}, "item 7")
    with pytest.raises(InputError, match="option 'samples' has a bad value 'two'"):
        item_options({"samples": "two"})
    with pytest.raises(InputError, match="--breaths"):
        base.with_item({"breaths": "loud"})
