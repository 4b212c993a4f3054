"""SSML subset -> our markup (tts/text/ssml.py) and its effect on the front end."""

import warnings

import pytest

from text2behaviour.core.errors import TextError
from text2behaviour.tts.text.frontend import analyze
from text2behaviour.tts.text.ssml import from_ssml, is_ssml


def _pauses(utt):
    return [t.duration for t in utt.tokens if t.kind == "pause"]


def test_breaks_and_speak_become_pauses():
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the supported subset warns about nothing
        utt = analyze('<speak>Hello there.<break time="500ms"/> Next <break time="1.2s" /> one'
                      ' <break/> more <break strength="strong"/> done.</speak>')
    assert _pauses(utt) == [0.5, 1.2, 0.3, 0.5]
    assert utt.words == ["Hello", "there", "Next", "one", "more", "done"]
    assert "less" not in utt.normalized and "speak" not in utt.normalized
    assert utt.rate == 1.0 and utt.warnings == []


@pytest.mark.parametrize("rate,factor", [("slow", 0.8), ("x-fast", 1.5), ("80%", 0.8), ("+20%", 1.2),
                                          ("-25%", 0.75), ("1.3", 1.3)])
def test_prosody_rate_sets_the_utterance_rate(rate, factor):
    utt = analyze(f'<speak><prosody rate="{rate}">We can talk about it.</prosody></speak>')
    assert utt.rate == pytest.approx(factor) and utt.warnings == []
    assert utt.words == ["We", "can", "talk", "about", "it"]


def test_partial_or_differing_rates_and_unknown_tags_warn():
    s = from_ssml('<speak>Start <prosody rate="fast">quick part</prosody> end</speak>')
    assert s.rate == 1.25 and len(s.warnings) == 1 and "whole text" in s.warnings[0]
    s = from_ssml('<speak><prosody rate="slow">a</prosody><prosody rate="fast">b</prosody></speak>')
    assert s.rate == 0.8 and "one speaking rate" in s.warnings[0]
    with pytest.warns(UserWarning, match="emphasis"):
        utt = analyze("<speak>It is <emphasis>really</emphasis> good &amp; cheap.</speak>")
    assert utt.words == ["It", "is", "really", "good", "and", "cheap"]
    assert len(utt.warnings) == 1 and "\n" not in utt.warnings[0]


def test_detection_keeps_our_markup_and_plain_text():
    assert not is_ssml("So <breath> uh, <pause=0.5> fine [um] 3 < 5")
    assert is_ssml("<speak>hi</speak>") and is_ssml("a <break/> b") and is_ssml("x <emphasis>y</emphasis>")
    utt = analyze('<speak>So <breath/> well <breath> ok</speak>')  # our markup inside SSML still works
    assert [t.kind for t in utt.tokens].count("breath") == 2 and utt.words == ["So", "well", "ok"]


@pytest.mark.parametrize("bad,msg", [('<break time="fast"/>', "500ms"), ('<break time="20s"/>', "at most"),
                                     ('<prosody rate="warp">x</prosody>', "rate"),
                                     ('<prosody rate="900%">x</prosody>', "outside"),
                                     ('<break strength="huge"/>', "strength")])
def test_bad_values_name_the_tag(bad, msg):
    with pytest.raises(TextError, match=msg):
        from_ssml(f"<speak>a {bad} b</speak>")
