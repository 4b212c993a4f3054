"""Copy-synthesis benchmark: analyse natural speech to the MelSpec, resynthesise, compare.

Metrics against the original recording (resampled to the MelSpec rate):
- LSD: log-spectral distance in dB over 0-8 kHz (the band the mel keeps), frames of the
  MelSpec STFT, power floored at -100 dB below the utterance peak; lower is better.
- STOI (pystoi, Taal et al. 2011), 0-1, higher is better. Phase-insensitive intelligibility proxy.
- RTF: synthesis time / audio duration for mel -> waveform (analysis excluded), torch on
  `--threads` threads (default 2), fastest of `--repeats` runs after one warm-up.

Default data: the public-domain LibriVox sentences of Debian's pocketsphinx-testdata
(`apt-get install pocketsphinx-testdata`; 16 kHz, 5 utterances, 24.7 s).

    .venv/bin/python benchmarks/vocoder_copysynth.py                     # Griffin-Lim sweep
    .venv/bin/python benchmarks/vocoder_copysynth.py --hifigan A.safetensors --no-sweep
    .venv/bin/python benchmarks/vocoder_copysynth.py --speed-presets     # untrained V1/V2/V3 RTF
"""

from __future__ import annotations

import argparse
import glob
import time

import numpy as np
import torch

from text2behaviour.core.audio import read_audio
from text2behaviour.core.features import MelSpec
from text2behaviour.vocoder import load_vocoder
from text2behaviour.vocoder.hifigan import HiFiGANConfig, HiFiGANGenerator
from text2behaviour.vocoder.load import HiFiGANVocoder

DEFAULT_GLOB = "/usr/share/pocketsphinx/test/data/librivox/*.wav"


def lsd_db(ref: np.ndarray, est: np.ndarray, spec: MelSpec) -> float:
    """Mean over frames of the RMS (over 0-fmax bins) difference of log power spectra, dB."""
    a = spec.magnitude(torch.from_numpy(ref)[None])[0].numpy() ** 2
    b = spec.magnitude(torch.from_numpy(est)[None])[0].numpy() ** 2
    n = min(a.shape[1], b.shape[1])
    a, b = a[:, :n], b[:, :n]
    keep = np.fft.rfftfreq(spec.n_fft, 1 / spec.sample_rate) <= spec.fmax
    floor = a.max() * 1e-10
    la = 10 * np.log10(np.maximum(a[keep], floor))
    lb = 10 * np.log10(np.maximum(b[keep], floor))
    return float(np.mean(np.sqrt(np.mean((la - lb) ** 2, axis=0))))


def stoi(ref: np.ndarray, est: np.ndarray, sr: int) -> float:
    from pystoi import stoi as _stoi

    n = min(len(ref), len(est))
    return float(_stoi(ref[:n], est[:n], sr, extended=False))


def evaluate(voc, wavs: list[np.ndarray], repeats: int) -> dict[str, float]:
    spec = voc.melspec
    mels = [torch.from_numpy(spec.mel_numpy(w))[None] for w in wavs]
    voc(mels[0][..., :50])  # warm-up (filter banks, kernels)
    lsds, stois, times = [], [], []
    total = sum(len(w) for w in wavs) / spec.sample_rate
    for _ in range(repeats):
        t0 = time.perf_counter()
        outs = [voc(m)[0].numpy() for m in mels]
        times.append(time.perf_counter() - t0)
    for w, y in zip(wavs, outs, strict=True):
        ref = w[: len(y)]
        lsds.append(lsd_db(ref, y[: len(ref)], spec))
        stois.append(stoi(ref, y[: len(ref)], spec.sample_rate))
    return {"lsd_db": float(np.mean(lsds)), "stoi": float(np.mean(stois)),
            "rtf": min(times) / total}  # min: the least disturbed run on a shared machine


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--files", default=DEFAULT_GLOB, help="glob of held-out recordings")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--iters", default="0,8,16,32,64,100", help="Griffin-Lim iteration counts to sweep")
    ap.add_argument("--no-sweep", action="store_true")
    ap.add_argument("--hifigan", nargs="*", default=[], help="vocoder artifacts to evaluate")
    ap.add_argument("--speed-presets", action="store_true", help="RTF of untrained V1/V2/V3 generators")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    spec = MelSpec()
    files = sorted(glob.glob(args.files))
    if not files:
        raise SystemExit(f"no files match {args.files} (apt-get install pocketsphinx-testdata)")
    wavs = [read_audio(f, spec.sample_rate)[0] for f in files]
    dur = sum(len(w) for w in wavs) / spec.sample_rate
    print(f"{len(files)} files, {dur:.1f} s, torch {torch.__version__}, {args.threads} threads")
    print("| vocoder | LSD dB (lower better) | STOI | RTF |")
    print("|---|---|---|---|")

    def row(name, voc):
        r = evaluate(voc, wavs, args.repeats)
        print(f"| {name} | {r['lsd_db']:.2f} | {r['stoi']:.3f} | {r['rtf']:.4f} |", flush=True)

    if not args.no_sweep:
        for n in [int(x) for x in args.iters.split(",")]:
            row(f"fast Griffin-Lim, NNLS, {n} it, momentum 0.99", load_vocoder("griffinlim", n_iter=n))
        row("plain Griffin-Lim (momentum 0), NNLS, 32 it", load_vocoder("griffinlim", n_iter=32, momentum=0.0))
        row("fast Griffin-Lim, clamped pinv, 32 it", load_vocoder("griffinlim", n_iter=32, inversion="pinv"))
        row("fast Griffin-Lim, NNLS 0 updates, 32 it", load_vocoder("griffinlim", n_iter=32, nnls_iters=0))
    for path in args.hifigan:
        voc = load_vocoder(path)
        row(f"{voc.name} ({path})", voc)
    if args.speed_presets:
        for name in ("v1", "v2", "v3"):
            torch.manual_seed(0)
            g = HiFiGANGenerator(HiFiGANConfig.preset(name), weight_norm=False)
            voc = HiFiGANVocoder(g, spec, name=f"HiFi-GAN {name.upper()} (untrained: RTF only)")
            r = evaluate(voc, wavs[:1], args.repeats)
            print(f"| {voc.name} | - | - | {r['rtf']:.4f} |", flush=True)


if __name__ == "__main__":
    main()
