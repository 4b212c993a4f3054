"""Outputs of the shipped models (text2behaviour/assets/models) pinned by a committed fixture.

`compute()` runs the shipped TTS on two fixed sentences (log-mel, token timings), Griffin-Lim
on the first mel (waveform), and the shipped gesture model on a fixed synthetic waveform (two
samples with fixed seeds: model features and the BVH channels). Each file
tests/fixtures/shipped_outputs/<machine>.npz holds those arrays as one machine computed them,
with its fingerprint (library versions, CPU model); test_shipped_outputs.py compares against the
file of the machine it runs on (exactly) or, on a machine without one, against another's
(within float32 summation-order differences).

Add this machine's file when outputs are unchanged (run the test first: it must pass within the
cross-machine tolerance):

    .venv/bin/python -m tests.integration.shipped_outputs --add

Regenerate (only when a change of outputs is intended, e.g. a retrained shipped model or a new
BVH root convention; say so in the commit message): without --add, this machine's file is
written and every other machine's file is removed, since it pins the old outputs.
"""

from __future__ import annotations

import hashlib
import os
import platform
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
FIXTURES = ROOT / "tests" / "fixtures" / "shipped_outputs"
MODELS = ROOT / "text2behaviour" / "assets" / "models"
SENTENCES = ("Hello, this is a test.", "Um, well. [breath] Yes.")
GESTURE_SR, GESTURE_SECONDS, GESTURE_SEED = 16000, 2.0, 7


def fingerprint() -> str:
    """Library versions and CPU model: outputs are expected bit-identical where this matches."""
    import torch

    cpu = platform.processor()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return f"torch {torch.__version__}; numpy {np.__version__}; {platform.machine()}; {cpu}"


def fixture_path(print_: str) -> Path:
    """This fingerprint's file: a short hash, so CPU names need no escaping."""
    return FIXTURES / f"{hashlib.sha1(print_.encode()).hexdigest()[:12]}.npz"


def reference() -> tuple[dict[str, np.ndarray], bool]:
    """The pinned arrays and whether they came from this very machine (then they must be equal)."""
    own = fixture_path(fingerprint())
    files = sorted(FIXTURES.glob("*.npz"))
    if not files:
        raise FileNotFoundError(f"no fixture in {FIXTURES}")
    path = own if own.is_file() else files[0]
    with np.load(path) as z:
        return {k: z[k] for k in z.files}, path == own


def fixed_wav() -> np.ndarray:
    """2 s of speech-like noise: seeded noise under a 4 Hz syllable envelope with a pause."""
    rng = np.random.default_rng(0)
    t = np.arange(int(GESTURE_SR * GESTURE_SECONDS)) / GESTURE_SR
    env = np.clip(np.sin(2 * np.pi * 4.0 * t), 0, None) * (t < 1.4)
    return (0.3 * env * rng.standard_normal(t.size)).astype(np.float32)


def compute() -> dict[str, np.ndarray]:
    import torch

    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # the thread count can change float summation order
    try:
        return _compute()
    finally:
        torch.set_num_threads(threads)


def _compute() -> dict[str, np.ndarray]:
    """The default engines (numpy on the CPU: tts/runtime.py, core/spectral_numpy.py, gesture/runtime.py)."""
    from text2behaviour.gesture.inference import GestureModel
    from text2behaviour.tts.inference import TTS
    from text2behaviour.vocoder import load_vocoder

    out: dict[str, np.ndarray] = {}
    tts = TTS.from_artifact(MODELS / "tts-demo.safetensors")
    for i, text in enumerate(SENTENCES):
        o = tts.synthesize(text, seed=0)
        out[f"mel{i}"] = np.asarray(o.mel, np.float32)
        out[f"timings{i}"] = np.array([[t["start"], t["end"]] for t in o.tokens], np.float64)
    voc = load_vocoder("griffinlim", melspec=tts.melspec)
    out["wav0"] = voc.vocode_numpy(out["mel0"]).astype(np.float32)  # the Synthesizer's path (numpy)
    g = GestureModel.from_artifact(MODELS / "gesture-demo.safetensors")
    motion = g.sample(fixed_wav(), GESTURE_SR, temperature=0.8, seed=GESTURE_SEED, n_samples=2)
    out["motion"] = np.asarray(motion, np.float32)
    out["bvh"] = np.stack([g.to_bvh(m).motion for m in motion])
    return out


def main(argv: list[str]) -> None:
    # As under pytest (tests/conftest.py): OpenMP/OpenBLAS read their thread count when they load,
    # and on some CPUs (an AMD EPYC) numpy's 2-thread sums differ from its 1-thread ones (the
    # gesture samples by 8e-6), so restart with one thread set before anything is imported.
    if os.environ.get("OMP_NUM_THREADS") != "1":
        os.environ["OMP_NUM_THREADS"] = "1"
        os.execv(sys.executable, [sys.executable, "-m", "tests.integration.shipped_outputs", *argv])
    arrays = compute()
    path = fixture_path(fingerprint())
    FIXTURES.mkdir(parents=True, exist_ok=True)
    if "--add" not in argv:
        for stale in FIXTURES.glob("*.npz"):
            stale.unlink()
    np.savez_compressed(path, fingerprint=np.array(fingerprint()), **arrays)
    sizes = ", ".join(f"{k} {v.shape}" for k, v in arrays.items())
    print(f"wrote {path} ({path.stat().st_size / 1e3:.0f} kB): {sizes}", file=sys.stderr)


if __name__ == "__main__":
    main(sys.argv[1:])
