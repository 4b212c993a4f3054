"""Defaults shared by gesture inference and the user-facing options (no heavy imports, so the
CLI can read them at start-up)."""

__all__ = ["DEFAULT_TEMPERATURE", "DEFAULT_SMOOTHING"]

# Sampling temperature unless one is given (GestureModel.sample, Synthesizer, CLI, batch):
# chosen by measurement so that the shipped model's hand speed and jerk on unseen speech lie
# within 15 % of the training motion's (benchmarks/style_adherence.py --temperatures, docs/gesture.md)
DEFAULT_TEMPERATURE = 1.2
# Output smoothing: the standard deviation (in frames) of a zero-phase Gaussian over time applied
# to the sampled pose features (0: none); removes the frame-to-frame jitter of free-running flows.
# No temperature alone meets the 15 % target (the jerk stays 5-8x the training motion's); the
# shipped model at T = 1.2 with 1 frame of smoothing does: hand speed 1.06x, jerk 0.99x
# (docs/gesture.md, "Default temperature and smoothing")
DEFAULT_SMOOTHING = 1.0
