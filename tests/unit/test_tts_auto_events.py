"""`--breaths auto` / `--fillers auto`: breaths only at phrase boundaries, fillers only at the corpus
recipe's sites, never beside an event the user wrote nor beside another automatic one.

Each text lists its phrase boundaries by hand, as the number of (non-filler) words before the
boundary: sentence ends, clause punctuation, and clause boundaries without punctuation. An
automatic breath must lie at one of them; the planner need not use all of them.
"""

import pytest

from text2behaviour.tts.text.frontend import analyze

TEXTS = [
    # 0 Yesterday 1 after 2 work 3 I 4 went 5 to 6 the 7 market | 8 and 9 then 10 I 11 bought ... 19 who
    ("Yesterday after work I went to the market and then I bought some apples and pears for my mother who "
     "lives nearby.", {8, 19}),
    ("I went to the market this morning, and I bought apples and pears and plums and some bread for the whole "
     "family. Then I walked home slowly along the river, which took a long time.", {7, 22, 30}),
    ("So [breath] I think that is right. [breath] And then we left the house.", {1, 6}),
    ("When the rain finally stopped, we walked down to the harbour; the boats were already out.", {5, 11}),
    ("My brother, who lives in a small town near the coast, works as a nurse at the local hospital.", {2, 11}),
    ("Well, um, I was not sure what to say, so I just smiled and nodded.", {1, 8}),
    ("The report was long and detailed, but nobody in the meeting had read it before the deadline.", {6}),
    ("First we mixed the flour and the sugar. Then we added the eggs, one at a time, and stirred.", {8, 13, 17}),
    ("If you need anything at all during the night, just ring the bell and someone will come.", {9, 13}),
    ("She opened the door slowly because she had heard a strange noise in the kitchen downstairs.", {5}),
    ("We waited at the station for almost an hour and the train still did not arrive.", {9}),
    ("Honestly — and I mean this — the film was far better than the book.", {1, 5}),
    ("There are three things to remember: stay calm, keep left, and call for help.", {6, 8, 10}),
    ("It was late. Everyone was tired. We went home.", {3, 6}),
    ("After the long meeting in the main office on the third floor of the building we finally went out for "
     "lunch together.", {15}),
    ("I told him that I would call, but [pause=0.4] he never answered, and I gave up.", {7, 8, 11}),
    ("Can you hear me? [breath] Good, then let us begin the lesson.", {4, 5}),
    ("The children played in the garden all afternoon, while their parents sat on the porch and talked about "
     "the old days.", {8, 15}),
    ("Um, I think so. Uh, maybe not.", {3}),
    ("We need eggs, milk, butter, flour, sugar, salt, pepper, oil, rice, beans, onions, garlic and tea.",
     set(range(3, 14))),
    ("In the end, the old man said that he would wait for us at the station until the very end.", {3}),
    ("When I got home I was hungry and then I made some soup with the last of the vegetables.", {4, 7}),
    ("Uh, [breath] so, um, where was I? [pause] Right, the budget.", {4, 5}),
]
SEEDS = range(10)
EVENTS = ("breath", "filler", "pause")
# the recipe's function words and clause starters (recipes/demo/spontaneous.py): a filler follows one
# of these or a punctuation mark, never a content word
AFTER_OK = set(
    "a an the and but or so because if when while that which who this these those his her their its my our "
    "your to of in on at for with from by about into as than then there is was are were be been has had have "
    "will would can could should i you he she we they it not very some any no all well".split()
)


def _items(utt) -> list[tuple]:
    """The utterance as items: ("w", word) per spoken word, ("filler", sym), ("breath",), ("pause", s),
    ("p", mark)."""
    out: list[tuple] = []
    seen: set[int] = set()
    for t in utt.tokens:
        if t.kind == "phone" and t.word not in seen:
            seen.add(t.word)
            out.append(("w", utt.words[t.word]))
        elif t.kind == "filler":
            out.append(("filler", t.symbol))
        elif t.kind == "breath":
            out.append(("breath",))
        elif t.kind == "pause":
            out.append(("pause", t.duration))
        elif t.kind == "punct":
            out.append(("p", t.symbol))
    return out


def _planned(text: str, seed: int, breaths: str = "auto", fillers: str = "auto") -> list[tuple[tuple, bool]]:
    """Items of the auto reading, each with True where the planner added it: the marked reading must be
    the auto reading with only breaths and fillers taken out."""
    auto = _items(analyze(text, breaths=breaths, fillers=fillers, seed=seed))
    marked = _items(analyze(text))
    out, k = [], 0
    for it in auto:
        if k < len(marked) and it == marked[k]:
            out.append((it, False))
            k += 1
        else:
            assert it[0] in ("breath", "filler"), f"{text!r} seed {seed}: {it} is not the user's and not an event"
            out.append((it, True))
    assert k == len(marked), f"{text!r} seed {seed}: user markup or words lost"
    return out


def _neighbours(items: list[tuple[tuple, bool]], i: int) -> tuple:
    """The nearest non-punctuation items before and after index i (None at either end)."""
    left = next((items[j] for j in range(i - 1, -1, -1) if items[j][0][0] != "p"), None)
    right = next((items[j] for j in range(i + 1, len(items)) if items[j][0][0] != "p"), None)
    return left, right


@pytest.mark.parametrize("text, bounds", TEXTS)
def test_auto_breaths_only_at_phrase_boundaries(text, bounds):
    for seed in SEEDS:
        n_words = 0
        for it, auto in _planned(text, seed):
            if it[0] == "w":
                n_words += 1
            elif it[0] == "breath" and auto:
                assert n_words in bounds, f"{text!r} seed {seed}: breath after word {n_words}, not a phrase boundary"


@pytest.mark.parametrize("text, bounds", TEXTS)
def test_no_auto_event_beside_another_event(text, bounds):
    for seed in SEEDS:
        items = _planned(text, seed)
        for i, (it, auto) in enumerate(items):
            if not auto:
                continue
            left, right = _neighbours(items, i)
            where = f"{text!r} seed {seed}: automatic {it[0]} at item {i}"
            assert left is not None and right is not None, f"{where} at the start or end"
            assert left[0][0] == "w", f"{where} beside {'automatic' if left[1] else 'written'} {left[0][0]}"
            assert right[0][0] == "w", f"{where} beside {'automatic' if right[1] else 'written'} {right[0][0]}"


@pytest.mark.parametrize("text, bounds", TEXTS)
def test_auto_fillers_at_recipe_sites(text, bounds):
    for seed in SEEDS:
        items = _planned(text, seed, breaths="marked")
        for i, (_, auto) in enumerate(items):
            if auto:
                punct_before = items[i - 1][0][0] == "p"
                prev = next(x for x, _ in reversed(items[:i]) if x[0] == "w")[1].lower()
                assert punct_before or prev in AFTER_OK, f"{text!r} seed {seed}: filler after content word {prev!r}"
        n_fill = sum(auto for _, auto in items)
        sentences = max(1, sum(it[0] == "p" and it[1] in ".?!" for it, _ in items))
        assert n_fill <= 2 * sentences


def test_reported_faults_are_gone():
    """The two faults of issue 29 as `t2b text ... --breaths auto --fillers auto --seed S` showed them."""
    a = TEXTS[0][0]  # "... the market and then I [breath] bought some ..." at seeds 0-3
    b = TEXTS[2][0]  # "[breath] [uh] And" (seed 1), "[breath] [um] And" (3, 5), "So [breath] [um] I" (4)
    for seed in range(40):
        norm_a = analyze(a, breaths="auto", fillers="auto", seed=seed).normalized
        norm_b = analyze(b, breaths="auto", fillers="auto", seed=seed).normalized
        assert "then I [breath]" not in norm_a and "[breath] bought" not in norm_a
        for norm in (norm_a, norm_b):
            for pair in ("[breath] [uh]", "[breath] [um]", "[uh] [breath]", "[um] [breath]", "[breath] [breath]"):
                assert pair not in norm, (seed, norm)
        assert norm_b.count("[breath]") == 2  # the user's two, none added beside them


def test_long_groups_split_at_a_boundary_not_mid_clause():
    # a clause with no boundary is left whole, however long
    long_clause = ("After the long meeting in the main office on the third floor of the building we finally went "
                   "out for lunch together.")
    assert analyze(long_clause, breaths="auto").normalized.count("[breath]") == 0
    # a comma too early for a clause breath (3 words) still splits a 20-word group
    assert analyze("In the end, the old man said that he would wait for us at the station until the very end.",
                   breaths="auto").normalized.startswith("In the end, [breath] the old man")
    # no punctuation: a conjunction that opens a clause
    assert "slowly [breath] because she" in analyze(
        "She opened the door slowly because she had heard a strange noise in the kitchen downstairs.",
        breaths="auto").normalized
    # a sentence end always, a clause mark once the group has 5 words
    assert analyze("It was late. Everyone was tired. We went home.", breaths="auto").normalized == (
        "It was late. [breath] Everyone was tired. [breath] We went home.")


def test_written_markup_kept_and_planning_seeded():
    for text, _ in TEXTS:
        for seed in (0, 3):
            a = analyze(text, breaths="auto", fillers="auto", seed=seed)
            assert a.to_json() == analyze(text, breaths="auto", fillers="auto", seed=seed).to_json()
            _planned(text, seed)  # the marked reading is this one less automatic breaths and fillers


def test_filler_rate_near_config():
    """filler_rate (0.05 a word) is the expected count before the spacing and per-sentence limits."""
    counts, words = 0, 0
    for text, _ in TEXTS:
        for seed in range(20):
            items = _planned(text, seed, breaths="marked")
            counts += sum(auto for _, auto in items)
            words += sum(it[0] == "w" for it, _ in items)
    assert 0.025 < counts / words <= 0.05
