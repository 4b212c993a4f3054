"""Objective evaluation: gesture metrics (jerk, acceleration, speed histograms, Hellinger,
Fréchet Gesture Distance, style adherence, diversity) and TTS metrics (alignment health,
durations, breath/filler realisation, optional pocketsphinx WER), with Markdown + PNG reports.

May import core, gesture, tts and vocoder; only pipeline and the CLI import it.
"""
