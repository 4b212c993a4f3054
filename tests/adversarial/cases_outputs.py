"""Adversarial cases of issue 33 (outputs): appended to cases.CASES (imported at the end of cases.py)."""

from __future__ import annotations

from .cases import SYNTH, add, write  # noqa: F401
