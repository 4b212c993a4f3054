"""Outputs of the shipped models (text2behaviour/assets/models) pinned by a committed fixture.

`compute()` runs the shipped TTS on two fixed sentences (log-mel, token timings, and the timings and
visemes NAME.json gives: tts.visemes.fold_tokens and visemes), Griffin-Lim
on the first mel (waveform), and the shipped gesture model on a fixed synthetic waveform (two
samples with fixed seeds: model features and the BVH channels). tests/fixtures/shipped_outputs/
reference.npz holds those arrays as one machine computed them, with its fingerprint (library
versions, CPU model: for information only, since VMs that report the same CPU name can still
sum float32 in another order). test_shipped_outputs.py compares against it within measured
tolerances; `compute(**variant)` makes the real changes those tolerances must still catch.

Regenerate only when a change of outputs is intended (a retrained shipped model, a new BVH root
convention; say so in the commit message), after the test has failed for that reason:

    .venv/bin/python -m tests.integration.shipped_outputs
"""

from __future__ import annotations

import os
import platform
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
FIXTURE = ROOT / "tests" / "fixtures" / "shipped_outputs" / "reference.npz"
MODELS = ROOT / "text2behaviour" / "assets" / "models"
SENTENCES = ("Hello, this is a test.", "Um, well. [breath] Yes.")
GESTURE_SR, GESTURE_SECONDS, GESTURE_SEED = 16000, 2.0, 7


def fingerprint() -> str:
    """Library versions and CPU model of the machine that wrote the fixture (information only)."""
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


def reference() -> dict[str, np.ndarray]:
    """The pinned arrays (and the writer's fingerprint)."""
    with np.load(FIXTURE) as z:
        return {k: z[k] for k in z.files}


def fixed_wav() -> np.ndarray:
    """2 s of speech-like noise: seeded noise under a 4 Hz syllable envelope with a pause."""
    rng = np.random.default_rng(0)
    t = np.arange(int(GESTURE_SR * GESTURE_SECONDS)) / GESTURE_SR
    env = np.clip(np.sin(2 * np.pi * 4.0 * t), 0, None) * (t < 1.4)
    return (0.3 * env * rng.standard_normal(t.size)).astype(np.float32)


def compute(**variant) -> dict[str, np.ndarray]:
    """The pinned arrays, or those of a variant (see _compute) that the tolerances must catch."""
    import torch

    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # the thread count can change float summation order
    try:
        return _compute(**variant)
    finally:
        torch.set_num_threads(threads)


# Buffers, not weights: norm statistics, the flows' fixed masks, permutations and signs.
_NOT_TRAINED = ("running_mean", "running_var", "num_batches_tracked", "mask", "eye", "perm", "sign_s", "initialised")


def perturbed_artifact(src: Path, dst: Path, step: float = 1e-5, seed: int = 0) -> Path:
    """A copy of a model artifact as one more optimiser step would leave it: every float tensor
    moved by +-`step` (Adam moves each weight by about its learning rate per step; the demo
    recipes' final rates are 1e-4 to 1e-3, so 1e-5 is smaller than any real retraining)."""
    from safetensors import safe_open
    from safetensors.numpy import save_file

    rng = np.random.default_rng(seed)
    with safe_open(str(src), framework="numpy") as f:
        meta = f.metadata()
        tensors = {k: f.get_tensor(k) for k in f.keys()}
    for k, v in tensors.items():
        if v.dtype.kind == "f" and not k.endswith(_NOT_TRAINED):
            tensors[k] = (v + step * rng.choice([-1.0, 1.0], v.shape)).astype(v.dtype)
    save_file(tensors, str(dst), metadata=meta)
    return dst


def _compute(engine: str = "numpy", tts_path: Path | None = None, gesture_path: Path | None = None,
             tts_seed: int = 0, gesture_seed: int = GESTURE_SEED, n_iter: int | None = None) -> dict[str, np.ndarray]:
    """engine "numpy" (the default engines: tts/runtime.py, core/spectral_numpy.py,
    gesture/runtime.py) or "torch"; the other arguments make the variants whose change the
    tolerances must detect (another model file, seed or Griffin-Lim iteration count)."""
    from text2behaviour.gesture.inference import GestureModel
    from text2behaviour.tts.inference import TTS
    from text2behaviour.tts.visemes import VISEMES, fold_tokens, visemes
    from text2behaviour.vocoder import load_vocoder

    out: dict[str, np.ndarray] = {}
    tts = TTS.from_artifact(tts_path or MODELS / "tts-demo.safetensors", engine=engine)
    for i, text in enumerate(SENTENCES):
        o = tts.synthesize(text, seed=tts_seed)
        out[f"mel{i}"] = np.asarray(o.mel, np.float32)
        out[f"timings{i}"] = np.array([[t["start"], t["end"]] for t in o.tokens], np.float64)
        marks = fold_tokens(o.tokens, o.duration_s)  # NAME.json's tokens: [start, end, stress]
        out[f"marks{i}"] = np.array([[t["start"], t["end"], t.get("stress", 0)] for t in marks], np.float64)
        out[f"visemes{i}"] = np.array([[v["start"], v["end"], VISEMES.index(v["viseme"])]
                                       for v in visemes(marks, o.duration_s)], np.float64)
    opts = {**tts.griffinlim, **({} if n_iter is None else {"n_iter": n_iter})}  # as the Synthesizer
    voc = load_vocoder("griffinlim", melspec=tts.melspec, **opts)
    if engine == "numpy":
        out["wav0"] = voc.vocode_numpy(out["mel0"]).astype(np.float32)  # the Synthesizer's path (numpy)
    else:
        import torch

        out["wav0"] = voc(torch.from_numpy(out["mel0"])[None])[0].numpy().astype(np.float32)
    g = GestureModel.from_artifact(gesture_path or MODELS / "gesture-demo.safetensors", engine=engine)
    motion = g.sample(fixed_wav(), GESTURE_SR, temperature=0.8, seed=gesture_seed, n_samples=2)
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
    FIXTURE.parent.mkdir(parents=True, exist_ok=True)
    tmp = FIXTURE.with_suffix(".tmp.npz")
    np.savez_compressed(tmp, fingerprint=np.array(fingerprint()), **arrays)
    tmp.replace(FIXTURE)
    sizes = ", ".join(f"{k} {v.shape}" for k, v in arrays.items())
    print(f"wrote {FIXTURE} ({FIXTURE.stat().st_size / 1e3:.0f} kB): {sizes}", file=sys.stderr)

if __name__ == "__main__":
    main(sys.argv[1:])
