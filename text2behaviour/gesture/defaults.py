"""Defaults shared by gesture inference and the user-facing options (no heavy imports, so the
CLI can read them at start-up)."""

__all__ = ["DEFAULT_TEMPERATURE", "DEFAULT_SMOOTHING"]

# Sampling temperature unless one is given (GestureModel.sample, Synthesizer, CLI, batch):
# chosen by measurement so that the shipped model's hand speed and jerk on unseen speech lie
# within 15 % of the training motion's (benchmarks/style_adherence.py --temperatures, docs/gesture.md)
DEFAULT_TEMPERATURE = 1.2
# Output smoothing: the standard deviation (in frames) of a zero-phase Gaussian over time applied
# to the sampled pose features (0: none); removes the frame-to-frame jitter of free-running flows.
# No temperature alone meets the 15 % target (the jerk stays 5-8x the training motion's). 1 frame
# met it until the speech timing (gesture/timing.py) sped the hands up in speech: then hand speed
# 1.05x, jerk 1.42x; 1.1 frames: 0.98x / 1.10x (docs/gesture.md, "Default temperature and smoothing")
DEFAULT_SMOOTHING = 1.1
