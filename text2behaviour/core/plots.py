"""PNG figures (matplotlib, Agg backend, written atomically) shared by training and evaluation."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from text2behaviour.core.io import atomic_path

__all__ = ["figure", "save_figure", "alignment_plot"]


def figure(rows: int = 1, cols: int = 1, w: float = 6.0, h: float = 4.0):
    """(pyplot, figure, axes[rows, cols]) on the Agg backend (no display needed)."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(rows, cols, figsize=(w, h), squeeze=False)
    return plt, fig, ax


def save_figure(plt, fig, path: str | os.PathLike, dpi: int = 100) -> Path:
    """Write `fig` as PNG to `path` atomically and close it."""
    fig.tight_layout()
    with atomic_path(path, suffix=".png") as tmp:
        fig.savefig(tmp, dpi=dpi, format="png")
    plt.close(fig)
    return Path(path)


def alignment_plot(alignment: np.ndarray, path: str | os.PathLike, title: str = "") -> Path:
    """(T, N) attention or alignment as an image: output frames across, tokens up."""
    plt, fig, ax = figure(w=7, h=3.5)
    ax[0, 0].imshow(np.asarray(alignment).T, aspect="auto", origin="lower", interpolation="nearest")
    ax[0, 0].set(xlabel="output frame", ylabel="token", title=title)
    return save_figure(plt, fig, path)
