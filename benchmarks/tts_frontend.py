"""Front-end throughput in characters per second (normalise + markup + espeak phonemes).

    .venv/bin/python benchmarks/tts_frontend.py
"""

import time
import warnings

from text2behaviour.tts.text import phonemize
from text2behaviour.tts.text.frontend import analyze

SENTENCES = [
    "So [breath] uh, I think that's, um, right.",
    "Dr. Smith paid $5.50 for 3 apples on March 3rd, 2021 at 3:30 pm.",
    "The quick brown fox jumps over the lazy dog, and then it runs away into the forest.",
    "Visit https://www.example.com or mail info@example.org for 50% off!",
    "In 1999 the FBI and NASA spent 1,234,567 dollars [pause=0.5] on research.",
    "Well, um, we went home early because it was raining quite heavily outside.",
    "Temperatures ranged from -5°C to 10°C over the 2-week period.",
    "I don't know, er, maybe we should ask someone who has done this before.",
]


def main() -> None:
    text = SENTENCES * 50
    chars = sum(len(t) for t in text)
    warnings.simplefilter("ignore")
    phonemize._CACHE.clear()
    t0 = time.perf_counter()
    for t in text[: len(SENTENCES)]:
        analyze(t)
    cold = time.perf_counter() - t0
    t0 = time.perf_counter()
    for t in text:
        analyze(t)
    warm = time.perf_counter() - t0
    t0 = time.perf_counter()
    for t in text:
        analyze(t, breaths="auto", fillers="auto")
    auto = time.perf_counter() - t0
    print(f"cold (first pass, espeak start-up + uncached words): {sum(map(len, SENTENCES)) / cold:,.0f} chars/s")
    print(f"warm (word cache hit), marked:                    {chars / warm:,.0f} chars/s")
    print(f"warm, breaths=auto fillers=auto:                  {chars / auto:,.0f} chars/s")


if __name__ == "__main__":
    main()
