"""text2behaviour: text to synchronised spontaneous speech and full-body gesture.

Importing the package is cheap: nothing heavy (torch, espeak, models) is loaded until used.
"""

__version__ = "0.1.0"

__all__ = ["__version__", "Synthesizer", "SynthesisOptions"]


def __getattr__(name: str):
    # Lazy export so `import text2behaviour` stays fast and side-effect free.
    if name == "Synthesizer":
        from text2behaviour.pipeline.synthesizer import Synthesizer

        return Synthesizer
    if name == "SynthesisOptions":
        from text2behaviour.pipeline.options import SynthesisOptions

        return SynthesisOptions
    raise AttributeError(f"module 'text2behaviour' has no attribute {name!r}")
