import json
import warnings

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from text2behaviour.core.errors import InputError, TextError
from text2behaviour.tts.text.frontend import analyze
from text2behaviour.tts.text.markup import parse_markup
from text2behaviour.tts.text.normalize import normalize
from text2behaviour.tts.text.symbols import SymbolTable, default_symbols

KINDS = {"phone", "punct", "space", "breath", "filler", "pause"}


def _specials(utt):
    return [(t.symbol, t.kind) for t in utt.tokens if t.kind in ("breath", "filler", "pause")]


def test_exact_tokens_for_marked_input():
    utt = analyze("So [breath] uh, I think.")
    got = [(t.symbol, t.kind, t.word) for t in utt.tokens]
    assert got == [
        ("s", "phone", 0), ("ˈ", "phone", 0), ("oʊ", "phone", 0),
        ("[breath]", "breath", None),
        ("[uh]", "filler", 1),
        (",", "punct", None), (" ", "space", None),
        ("ˈ", "phone", 2), ("aɪ", "phone", 2), (" ", "space", None),
        ("θ", "phone", 3), ("ˈ", "phone", 3), ("ɪ", "phone", 3), ("ŋ", "phone", 3), ("k", "phone", 3),
        (".", "punct", None),
    ]
    assert utt.words == ["So", "uh", "I", "think"]


@pytest.mark.parametrize(
    "text, expected",
    [
        ("a (breath) b <breath> c [BREATH] d", [("[breath]", "breath")] * 3),
        ("well [um] er erm UHM [uh] so", [("[um]", "filler"), ("[uh]", "filler"), ("[um]", "filler"),
                                          ("[um]", "filler"), ("[uh]", "filler")]),
        ("wait [pause] then [pause=0.6] go", [("[pause]", "pause"), ("[pause]", "pause")]),
        ("[breath] um [pause=1] uh [breath]", [("[breath]", "breath"), ("[um]", "filler"), ("[pause]", "pause"),
                                               ("[uh]", "filler"), ("[breath]", "breath")]),
    ],
)
def test_markup_survives_in_order(text, expected):
    assert _specials(analyze(text)) == expected


def test_pause_durations_and_bad_pause():
    utt = analyze("a [pause=0.6] b [pause] c")
    assert [t.duration for t in utt.tokens if t.kind == "pause"] == [0.6, 0.3]
    assert "[pause=0.6]" in utt.normalized
    with pytest.raises(TextError, match="pause"):
        analyze("a [pause=abc] b")
    with pytest.raises(TextError, match="pause"):
        analyze("a [pause=99] b")


def test_filler_word_detection_off():
    utt = analyze("uh I um know [um]", fillers="none")
    assert all(t.kind != "filler" for t in utt.tokens)
    assert utt.words == ["uh", "I", "um", "know", "um"]
    assert analyze("uh I um know", fillers="marked").words == ["uh", "I", "um", "know"]


def test_breaths_none_keeps_timing_as_pause():
    utt = analyze("a [breath] b", breaths="none")
    assert _specials(utt) == [("[pause]", "pause")]


def test_auto_breaths_and_fillers_reproducible():
    text = ("I went to the market this morning, and I bought apples and pears and plums and some bread "
            "for the whole family. Then I walked home slowly along the river, which took a long time.")
    a = analyze(text, breaths="auto", fillers="auto", seed=5)
    b = analyze(text, breaths="auto", fillers="auto", seed=5)
    assert a.to_json() == b.to_json()
    kinds = [t.kind for t in a.tokens]
    assert kinds.count("breath") == 3  # at the two clause commas and the sentence end
    assert kinds[0] != "breath" and kinds[-1] != "breath"
    # the 15-word clause "and I bought ... family" has no phrase boundary inside: it is not split
    # (tests/unit/test_tts_auto_events.py: breaths only at phrase boundaries)
    assert analyze(text, breaths="auto").normalized == (
        "I went to the market this morning, [breath] and I bought apples and pears and plums and some bread "
        "for the whole family. [breath] Then I walked home slowly along the river, [breath] which took a long time.")
    rates = [sum(t.kind == "filler" for t in analyze(text, fillers="auto", seed=s).tokens) for s in range(20)]
    assert len(set(rates)) > 1 and 0 < sum(rates) / 20 < 5


def test_bad_modes_and_types():
    with pytest.raises(InputError, match="breaths"):
        analyze("hi", breaths="sometimes")
    with pytest.raises(InputError):
        analyze(3)  # type: ignore[arg-type]
    with pytest.raises(TextError, match="nothing to read"):
        analyze("   ")


def test_newlines_and_tabs_are_word_breaks_without_warning():
    got, warns = normalize("Hello there.\nHow are\tyou?\r\n")
    assert got == "Hello there. How are you?"
    assert warns == []


def test_emoji_dropped_with_warning():
    with pytest.warns(UserWarning, match="unsupported"):
        utt = analyze("hello 😀 world")
    assert utt.words == ["hello", "world"]


def test_unknown_bracket_markup_is_read_as_text_with_one_warning():
    with pytest.warns(UserWarning, match=r"unknown markup \[laugh\] \[ Cough \] read as text; known: \[breath\]"):
        utt = analyze("Well [laugh] that was [ Cough ] fun [laugh] [breath] [pause=0.2] um.")
    assert [w for w in utt.warnings if "unknown markup" in w] == [
        "unknown markup [laugh] [ Cough ] read as text; known: [breath] [uh] [um] [er] [erm] [uhm] [pause] "
        "[pause=SECONDS]"]
    assert utt.words.count("laugh") == 2 and "Cough" in utt.words  # read aloud, as the warning says
    assert [k for _, k in _specials(utt)] == ["breath", "pause", "filler"]
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # our markup, prose in brackets and citations warn about nothing
        for text in ("Hello [breath] [uh] (um) <pause> [pause=0.5] there.", "See [the note] above.", "As [1] says."):
            assert analyze(text).warnings == []


@pytest.mark.parametrize(
    "raw, expected",
    [
        ("I have 3 cats.", "I have three cats."),
        ("It was 1,234,567.", "It was one million two hundred thirty four thousand five hundred sixty seven."),
        ("the 21st and 2nd", "the twenty first and second"),
        ("pi is 3.14", "pi is three point one four"),
        ("it is -5 out", "it is minus five out"),
        ("pages 5-10", "pages five to ten"),
        ("in 1999 and 2005", "in nineteen ninety nine and two thousand five"),
        ("the 1980s", "the nineteen eighties"),
        ("at 3:30 pm", "at three thirty pee em"),
        ("at 7:00", "at seven o'clock"),
        ("on March 3rd", "on March third"),
        ("on 12/25/2020", "on December twenty fifth, twenty twenty"),
        ("costs $5.50", "costs five dollars and fifty cents"),
        ("£3 million", "three million pounds"),
        ("it is 50%", "it is fifty percent"),
        ("ran 5 km", "ran five kilometers"),
        ("Dr. Smith and Mr. Jones", "Doctor Smith and mister Jones"),
        ("St. Paul on Main St.", "Saint Paul on Main Street"),
        ("the FBI and NASA", "the eff bee eye and NASA"),
        ("mail bob@example.com", "mail bob at example dot com"),
        ("see https://example.org/a", "see example dot org slash a"),
        ("you & me + #1", "you and me plus number one"),
        ("“naïve” café — ok…", "naive cafe — ok…"),
    ],
)
def test_normalizer_table(raw, expected):
    got, warns = normalize(raw)
    assert got == expected
    assert warns == []


def test_symbol_round_trip_and_unknown():
    table = default_symbols()
    utt = analyze("Hello [breath] um, world [pause=0.2] again!")
    ids = table.encode(utt.symbols)
    assert ids[-1] == table.end_id and 0 not in ids
    assert table.decode(ids) == utt.symbols
    again = SymbolTable.from_list(json.loads(json.dumps(table.to_list())))
    assert again == table and again.encode(utt.symbols) == ids
    with pytest.raises(TextError, match="'Ж'"):
        table.encode(["a", "Ж"])


def test_markup_parser_keeps_text():
    parts = parse_markup("a[breath]b(uh)c")
    assert parts[0] == "a" and parts[2] == "b" and parts[4] == "c"


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.text(max_size=80))
def test_any_unicode_gives_tokens_or_text_error(text):
    table = default_symbols()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            utt = analyze(text)
        except TextError as e:
            assert str(e) and "\n" not in str(e)
            return
    assert utt.tokens
    assert {t.kind for t in utt.tokens} <= KINDS
    table.encode(utt.symbols)  # every symbol is in the table
    for t in utt.tokens:
        assert (t.word is not None) == (t.kind in ("phone", "filler"))
        if t.word is not None:
            assert 0 <= t.word < len(utt.words)


def test_cli_text_json():
    from typer.testing import CliRunner

    from text2behaviour.cli import app

    r = CliRunner().invoke(app, ["text", "--json", "So [breath] um, yes."])
    assert r.exit_code == 0, r.output
    d = json.loads(r.stdout)
    assert set(d) == {"normalized", "tokens"}
    assert [t["kind"] for t in d["tokens"] if t["kind"] in ("breath", "filler")] == ["breath", "filler"]
    r = CliRunner().invoke(app, ["text", "hi", "--breaths", "bad"])
    assert r.exit_code == 2 and "breaths" in r.output


@pytest.mark.parametrize("text, expected", [
    ("on the 2nd of May", "on the second of May"),
    ("The 3rd of June", "The third of June"),
    ("on 4 July", "on the fourth of July"),
    ("May 2nd", "May second"),
])
def test_day_of_month_has_one_article(text, expected):
    assert " ".join(normalize(text)[0].split()) == expected
