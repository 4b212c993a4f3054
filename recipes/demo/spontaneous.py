"""Rewrite read sentences into spontaneous-style annotated utterances.

An utterance is a list of events; `to_text` gives the transcript with the project's
markup: `[breath]`, fillers `uh` / `um` as plain words, `[pause]` (default length) and
`[pause=0.4]` (seconds). Example:

    [breath] He was, um, supremely confident. [breath] What does the uh law say?

Fillers go at plausible phrase boundaries: after a clause-initial function word
("and uh"), between a function word and a content word ("the um hegemony"), after a
comma, or sentence-initially ("Um, what ..."). Breaths go between breath groups
(utterance start, sentence and clause boundaries); a breath group is kept to about
1-12 s by the estimated speaking rate. Everything is deterministic given the RNG.
"""

from __future__ import annotations

import random
from dataclasses import dataclass, field

FUNCTION_WORDS = set(
    "a an the and but or so because if when while that which who this these those his her "
    "their its my our your to of in on at for with from by about into as than then there "
    "is was are were be been has had have will would can could should i you he she we they it "
    "not very some any no all".split()
)
CLAUSE_STARTERS = set("and but so because if when while then well i he she we they you it there".split())
PAUSE_VALUES = (0.2, 0.3, 0.4, 0.5, 0.6, 0.8)
DEFAULT_PAUSE_S = 0.3  # what a bare `[pause]` means when we render it


@dataclass
class SpontaneousConfig:
    filler_rate: float = 0.12  # probability per candidate filler site
    max_fillers_per_sentence: int = 2
    breath_at_start: float = 0.6  # probability of [breath] opening an utterance
    breath_between_sentences: float = 0.8
    breath_at_clause: float = 0.35  # at a comma/semicolon, when the group so far is >= 1.5 s
    pause_rate: float = 0.5  # at a sentence/clause boundary without a breath
    pause_after_filler: float = 0.25  # hesitation pause: "the uh [pause=0.3] hegemony"
    words_per_s: float = 2.7  # teacher speaking rate, for breath-group lengths
    max_group_s: float = 12.0
    target_s: tuple[float, float] = (2.0, 10.0)  # planned utterance length range
    max_words: int = 18  # longer sentences are not used (utterances must stay <= 12 s)


@dataclass
class Event:
    kind: str  # "words" | "filler" | "breath" | "pause"
    text: str = ""  # words / filler token
    pause_s: float | None = None  # explicit pause length, None = default

    def markup(self) -> str:
        if self.kind == "breath":
            return "[breath]"
        if self.kind == "pause":
            return "[pause]" if self.pause_s is None else f"[pause={self.pause_s:g}]"
        return self.text


@dataclass
class Plan:
    """One planned utterance: its id, the source sentences and the event list."""

    uid: str
    sentences: list[str]
    events: list[Event] = field(default_factory=list)

    @property
    def text(self) -> str:
        return to_text(self.events)


def to_text(events: list[Event]) -> str:
    return " ".join(e.markup() for e in events if e.markup())


def _boundary(events: list[Event], rng: random.Random, cfg: SpontaneousConfig, p_breath: float) -> None:
    if rng.random() < p_breath:
        events.append(Event("breath"))
    elif rng.random() < cfg.pause_rate:
        explicit = rng.random() < 0.5
        events.append(Event("pause", pause_s=rng.choice(PAUSE_VALUES) if explicit else None))


def rewrite_sentence(sentence: str, rng: random.Random, cfg: SpontaneousConfig, group_words: int,
                     start_of_utt: bool) -> tuple[list[Event], int]:
    """Events for one sentence; returns (events, words in the current breath group at the end)."""
    words = sentence.split()
    low = [w.strip(",;.?!'").lower() for w in words]
    events: list[Event] = []
    run: list[str] = []
    n_fill = 0
    last_fill = -3  # word index after which the last filler went (-1: sentence-initial)

    def flush() -> None:
        if run:
            events.append(Event("words", " ".join(run)))
            run.clear()

    def filler() -> None:
        nonlocal n_fill
        flush()
        events.append(Event("filler", rng.choice(("uh", "um", "um", "uh", "uh"))))
        n_fill += 1
        if rng.random() < cfg.pause_after_filler:
            events.append(Event("pause", pause_s=rng.choice(PAUSE_VALUES[:3]) if rng.random() < 0.5 else None))

    # sentence-initial filler ("Um, what does ...") is rarer than the others
    if n_fill < cfg.max_fillers_per_sentence and rng.random() < cfg.filler_rate * 0.5 and not start_of_utt:
        filler()  # "um what does ...": the filler token stays bare and lower-case
        last_fill = -1
        words = [words[0][0].lower() + words[0][1:] if low[0] != "i" else words[0]] + words[1:]
    for i, w in enumerate(words):
        run.append(w)
        group_words += 1
        last = i == len(words) - 1
        if last:
            break
        site = 0.0
        if w.endswith((",", ";")):
            site = 1.0
        elif i == 0 and low[0] in CLAUSE_STARTERS:
            site = 1.0  # after a clause-initial word
        elif low[i] in FUNCTION_WORDS and low[i + 1] not in FUNCTION_WORDS and len(low[i + 1]) > 3:
            site = 0.8  # before a content word
        if w.endswith((",", ";")) and group_words / cfg.words_per_s >= 1.5:
            flush()
            before = len(events)
            _boundary(events, rng, cfg, cfg.breath_at_clause)
            if len(events) > before and events[-1].kind == "breath":
                group_words = 0
                continue
        if (site and i - last_fill >= 2 and n_fill < cfg.max_fillers_per_sentence
                and rng.random() < cfg.filler_rate * site):
            filler()
            last_fill = i
        if group_words / cfg.words_per_s > cfg.max_group_s - 1.0:
            flush()
            events.append(Event("breath"))
            group_words = 0
    flush()
    return events, group_words


def plan_utterances(sentences: list[str], n: int, seed: int, cfg: SpontaneousConfig | None = None,
                    prefix: str = "demo") -> list[Plan]:
    """Plan `n` utterances from the sentence pool in order; plan i depends only on (seed, i)
    and on the plans before it, so a larger `n` extends a smaller one unchanged."""
    cfg = cfg or SpontaneousConfig()
    pool = [s for s in sentences if len(s.split()) <= cfg.max_words]
    if not pool:
        raise ValueError("no usable sentences")
    plans: list[Plan] = []
    k = 0
    for i in range(n):
        rng = random.Random(f"{seed}:{i}")
        target = rng.uniform(*cfg.target_s)
        chosen: list[str] = []
        est = 0.0
        while not chosen or est + len(pool[k % len(pool)].split()) / cfg.words_per_s <= target:
            s = pool[k % len(pool)]
            chosen.append(s)
            est += len(s.split()) / cfg.words_per_s + 0.4
            k += 1
            if len(chosen) == 3:
                break
        plan = Plan(uid=f"{prefix}_{i:05d}", sentences=chosen)
        if rng.random() < cfg.breath_at_start:
            plan.events.append(Event("breath"))
        group = 0
        for j, s in enumerate(chosen):
            if j:
                before = len(plan.events)
                # breathe more often after a long breath group than after a short one
                p = cfg.breath_between_sentences * (1.0 if group / cfg.words_per_s >= 2.5 else 0.4)
                _boundary(plan.events, rng, cfg, p)
                if len(plan.events) > before and plan.events[-1].kind == "breath":
                    group = 0
            evs, group = rewrite_sentence(s, rng, cfg, group, start_of_utt=(j == 0))
            plan.events.extend(evs)
        plans.append(plan)
    return plans
