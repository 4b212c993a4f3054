"""English sentences from WordNet 3.0's example sentences (Debian package wordnet-base).

WordNet 3.0 licence (Princeton, permissive: use, copy, modify and distribute for any
purpose without fee, keeping the copyright notice). The example sentences are short,
modern, varied English ("he acted with the best of motives"), about 20k after cleaning.
"""

from __future__ import annotations

import os
import random
import re

WORDNET_DIR = "/usr/share/wordnet"
APT = "apt-get update && apt-get install -y wordnet-base"
_FILES = ("data.noun", "data.verb", "data.adj", "data.adv")
_ALLOWED = re.compile(r"^[A-Za-z][A-Za-z ,.;?!'-]*$")


def missing() -> str | None:
    if all(os.path.exists(os.path.join(WORDNET_DIR, f)) for f in _FILES):
        return None
    return f"text source WordNet not found in {WORDNET_DIR}: run `{APT}`"


_SUBJECTS = {"i", "you", "he", "she", "it", "we", "they", "there", "this", "that", "these", "those",
             "who", "what", "how", "why", "when", "where", "let", "don't", "do", "please"}
_FINITE = {"is", "was", "are", "were", "has", "had", "have", "will", "would", "can", "could", "did",
           "does", "do", "should", "may", "might", "must", "shall", "isn't", "wasn't", "don't",
           "didn't", "won't", "can't", "doesn't", "seems", "seemed", "became", "becomes"}


def _sentence_like(words: list[str]) -> bool:
    """Cheap test that an example is a clause, not a noun phrase ("a footed sofa")."""
    low = [w.strip(",;?!.'").lower() for w in words]
    return len(words) >= 4 and (low[0] in _SUBJECTS or any(w in _FINITE for w in low))


def clean(raw: str) -> str | None:
    """One WordNet example -> a tidy sentence, or None when it is odd (digits, symbols,
    quotations with attributions, fragments without a verb-like length)."""
    s = raw.strip().strip("`'\" ")
    s = s.replace("`", "'")
    if "--" in s or " - " in s or "''" in s:
        return None
    s = re.sub(r"\s+", " ", s)
    s = re.sub(r"\s+([,.;?!])", r"\1", s)
    if re.search(r"[,.;?!]'|(^|\s)'|'$", s):
        return None  # quotation marks (reported speech), not apostrophes
    if not _ALLOWED.match(s):
        return None
    words = s.split()
    if not 3 <= len(words) <= 25:
        return None
    if any(len(w.strip(",.;?!'-")) == 0 for w in words):
        return None
    if "." in s.rstrip(".") or not _sentence_like(words):
        return None
    s = s[0].upper() + s[1:]
    if s[-1] not in ".?!":
        s = s.rstrip(",;") + "."
    return s


def load_sentences(wordnet_dir: str = WORDNET_DIR) -> list[str]:
    """All cleaned, de-duplicated example sentences, sorted (order independent of file I/O)."""
    out: set[str] = set()
    for name in _FILES:
        with open(os.path.join(wordnet_dir, name), encoding="latin-1") as f:
            for line in f:
                if line.startswith("  ") or "|" not in line:
                    continue  # licence header / no gloss
                gloss = line.split("|", 1)[1]
                for raw in re.findall(r'"([^"]+)"', gloss):
                    s = clean(raw)
                    if s:
                        out.add(s)
    return sorted(out)


def split_sentences(seed: int, n_heldout: int = 50, wordnet_dir: str = WORDNET_DIR) -> tuple[list[str], list[str]]:
    """(training pool in seeded order, held-out test sentences): disjoint, deterministic by seed.

    Held-out sentences have 6-20 words so they make a fair intelligibility test; the
    training pool never contains them (compared case- and punctuation-insensitively).
    """
    sents = load_sentences(wordnet_dir)
    random.Random(seed).shuffle(sents)
    key = lambda s: re.sub(r"[^a-z ]", "", s.lower())  # noqa: E731
    heldout = [s for s in sents if 6 <= len(s.split()) <= 20][:n_heldout]
    held_keys = {key(s) for s in heldout}
    train = [s for s in sents if key(s) not in held_keys]
    return train, heldout
