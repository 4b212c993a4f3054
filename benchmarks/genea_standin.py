"""A stand-in GENEA 2020 corpus at real scale, and `t2b prepare genea` throughput + peak memory on it.

The real corpus cannot ship; this writes hours of synthetic data in its published layout
(recipes/genea2020/README.md, pipeline/corpora.py):

    OUT/Training_data/Audio/Recording_NNN.wav        48 kHz mono, 16-bit
    OUT/Training_data/Motion/Recording_NNN.bvh       60 fps, the 23-joint synthetic humanoid
    OUT/Training_data/Transcripts/Recording_NNN.json Google ASR JSON with word timings

Audio: phrases of voiced syllables (harmonics of a 95-140 Hz f0 under two formant peaks) and
fricatives (noise bursts), separated by pauses that mostly hold an inhalation (band noise
15-25 dB under the speech) as in spontaneous monologue; every syllable is a word of the
transcript. Motion: smooth random rotations (gesture/synthetic.py). Each recording is written
phrase by phrase, so generating costs no more memory for 4 h than for 1 h.

    # generate 2 h in recordings of 10 min (GENEA 2020 has 23 of ~10 min)
    .venv/bin/python benchmarks/genea_standin.py generate --hours 2 -o /tmp/genea-standin
    # measure prepare at 1 h and 4 h (one thread; nice it on a shared box); data deleted afterwards
    nice -n 10 .venv/bin/python benchmarks/genea_standin.py measure --hours 1 4
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

SR = 48000
FPS = 60.0
WORDS = "so I think that we went home and then uh it was fine you know the day was long um right".split()


def _syllable(rng, dur: float) -> np.ndarray:
    n = int(dur * SR)
    t = np.arange(n) / SR
    f0 = rng.uniform(95, 140) * (1 + 0.03 * np.sin(2 * np.pi * rng.uniform(3, 6) * t))
    phase = 2 * np.pi * np.cumsum(f0) / SR
    f1, f2 = rng.uniform(300, 800), rng.uniform(900, 2500)
    x = np.zeros(n)
    for k in range(1, 30):
        fk = k * f0.mean()
        if fk > 7000:
            break
        gain = np.exp(-((fk - f1) / 200) ** 2) + 0.5 * np.exp(-((fk - f2) / 300) ** 2) + 0.02
        x += gain * np.sin(k * phase)
    return x * np.hanning(n) / (np.sqrt(np.mean(x**2)) + 1e-9)


def _noise(rng, dur: float, lo: float, hi: float) -> np.ndarray:
    n = int(dur * SR)
    spec = np.fft.rfft(rng.standard_normal(n))
    f = np.fft.rfftfreq(n, 1 / SR)
    spec[(f < lo) | (f > hi)] = 0
    x = np.fft.irfft(spec, n)
    return x * np.hanning(n) / (np.sqrt(np.mean(x**2)) + 1e-9)


def _phrase(rng, t0: float) -> tuple[np.ndarray, list[dict]]:
    """A pause (mostly with a breath) then 5-13 syllables; returns audio and timed words."""
    parts, words, t = [], [], t0

    def add(x):
        nonlocal t
        parts.append(x)
        t += len(x) / SR

    if rng.random() < 0.8:
        add(np.zeros(int(rng.uniform(0.05, 0.2) * SR)))
        add(_noise(rng, rng.uniform(0.25, 0.5), 300, 3500) * 0.3 * 10 ** (-rng.uniform(15, 25) / 20))
        add(np.zeros(int(rng.uniform(0.05, 0.15) * SR)))
    else:
        add(np.zeros(int(rng.uniform(0.3, 0.6) * SR)))
    for _ in range(rng.integers(5, 14)):
        start = t
        add(0.3 * _syllable(rng, rng.uniform(0.12, 0.3)) * rng.uniform(0.5, 1.0))
        if rng.random() < 0.3:
            add(0.15 * _noise(rng, rng.uniform(0.06, 0.14), 3000, 8000))
        words.append({"start_time": f"{start:.3f}s", "end_time": f"{t:.3f}s",
                      "word": WORDS[int(rng.integers(len(WORDS)))]})
        if rng.random() < 0.2:
            add(np.zeros(int(rng.uniform(0.02, 0.08) * SR)))
    return np.concatenate(parts), words


def write_recording(base: Path, name: str, minutes: float, seed: int) -> float:
    import soundfile as sf

    from text2behaviour.gesture.bvh import write_bvh
    from text2behaviour.gesture.synthetic import synthetic_motion

    rng = np.random.default_rng(seed)
    target, t, words = minutes * 60, 0.0, []
    wav_path = base / "Audio" / f"{name}.wav"
    with sf.SoundFile(wav_path, "w", SR, 1, "PCM_16") as f:
        while t < target:
            x, w = _phrase(rng, t)
            x = np.clip(x + 3e-4 * rng.standard_normal(len(x)), -1, 1)
            f.write(x.astype(np.float32))
            t += len(x) / SR
            words += w
    write_bvh(base / "Motion" / f"{name}.bvh", synthetic_motion(int(t * FPS), fps=FPS, seed=seed))
    results = [{"alternatives": [{"transcript": " ".join(x["word"] for x in words[k:k + 8]), "confidence": 0.9,
                                  "words": words[k:k + 8]}]} for k in range(0, len(words), 8)]
    (base / "Transcripts" / f"{name}.json").write_text(json.dumps(results), encoding="utf-8")
    return t


def generate(out: Path, hours: float, minutes: float = 10.0, seed: int = 0) -> dict:
    base = out / "Training_data"
    for sub in ("Audio", "Motion", "Transcripts"):
        (base / sub).mkdir(parents=True, exist_ok=True)
    n = max(1, int(round(hours * 60 / minutes)))
    total = sum(write_recording(base, f"Recording_{i + 1:03d}", hours * 60 / n, seed + i) for i in range(n))
    size = sum(p.stat().st_size for p in out.rglob("*") if p.is_file())
    return {"recordings": n, "hours": total / 3600, "bytes": size}


# prepare_genea as `t2b prepare genea CORPUS -o OUT --config recipes/genea2020/gesture_data.toml`
# runs it (workers=1, so all in this process); peak RSS from getrusage
CHILD = r"""
import json, resource, sys
from text2behaviour.core.config import load_config
from text2behaviour.gesture.data import GestureDataConfig
from text2behaviour.pipeline.corpora import prepare_genea
base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
prepare_genea(sys.argv[1], sys.argv[2], load_config(GestureDataConfig, sys.argv[3]))
me, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
cpu = me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime
print(json.dumps({"base_mib": base / 1024, "peak_mib": max(me.ru_maxrss, kids.ru_maxrss) / 1024, "cpu_s": cpu}))
"""


def subset(corpus: Path, out: Path, n: int) -> Path:
    """A corpus of the first n recordings of `corpus` (symlinks: no second copy on disk)."""
    for sub, ext in (("Audio", ".wav"), ("Motion", ".bvh"), ("Transcripts", ".json")):
        d = out / "Training_data" / sub
        d.mkdir(parents=True, exist_ok=True)
        for p in sorted((corpus / "Training_data" / sub).glob(f"*{ext}"))[:n]:
            (d / p.name).symlink_to(p)
    return out


def measure(corpus: Path, n: int, root: Path) -> dict:
    """`prepare genea` (one thread) in a child on the first n recordings of `corpus`."""
    sub = subset(corpus, root / f"corpus-{n}", n)
    cfg = Path(__file__).resolve().parent.parent / "recipes" / "genea2020" / "gesture_data.toml"
    env = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    t0 = time.perf_counter()
    r = subprocess.run([sys.executable, "-c", CHILD, str(sub), str(root / "out"), str(cfg)],
                       capture_output=True, text=True, env=env)
    wall = time.perf_counter() - t0
    if r.returncode != 0:
        raise SystemExit(f"prepare failed ({r.returncode}): {r.stderr[-2000:]}")
    child = json.loads(r.stdout.strip().splitlines()[-1])
    summary = json.loads((root / "out" / "summary.json").read_text())
    out_bytes = sum(p.stat().st_size for p in (root / "out").rglob("*") if p.is_file() and not p.is_symlink())
    audio_s = sum(_wav_seconds(p) for p in (sub / "Training_data" / "Audio").glob("*.wav"))
    shutil.rmtree(sub)
    shutil.rmtree(root / "out")
    return {"recordings": n, "hours": audio_s / 3600, "prepare_s": wall, "peak_rss_mib": child["peak_mib"],
            "base_rss_mib": child["base_mib"], "cpu_s": child["cpu_s"], "out_bytes": out_bytes, "summary": summary}


def _wav_seconds(p: Path) -> float:
    import soundfile as sf

    return sf.info(str(p)).duration


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    g = sub.add_parser("generate")
    g.add_argument("--hours", type=float, required=True)
    g.add_argument("--minutes", type=float, default=10.0, help="length of each recording")
    g.add_argument("-o", "--out", type=Path, required=True)
    m = sub.add_parser("measure")
    m.add_argument("--hours", type=float, nargs="+", default=[1.0, 4.0])
    a = ap.parse_args()
    if a.cmd == "generate":
        print(json.dumps(generate(a.out, a.hours, a.minutes)))
        return
    root = Path(tempfile.mkdtemp(prefix="t2b-genea-standin-"))
    try:  # one corpus of the largest size; each size is prepared from its first recordings
        t0 = time.perf_counter()
        info = generate(root / "full", max(a.hours))
        print(f"generated {info['hours']:.2f} h in {info['recordings']} recordings of 10 min "
              f"({info['bytes'] / 2**30:.2f} GiB) in {time.perf_counter() - t0:.0f} s", flush=True)
        for h in sorted(a.hours):
            r = measure(root / "full", max(1, int(round(h * 6))), root)
            s = r["summary"]
            print(f"{r['hours']:.2f} h ({r['recordings']} recordings): prepare genea {r['prepare_s']:.0f} s wall "
                  f"({r['hours'] * 3600 / r['prepare_s']:.1f}x real time), {r['cpu_s']:.0f} CPU s "
                  f"({r['hours'] * 3600 / r['cpu_s']:.1f}x real time per core), peak RSS {r['peak_rss_mib']:.0f} MiB "
                  f"(after imports {r['base_rss_mib']:.0f}); {s.get('gesture_clips')} gesture clips, "
                  f"{s.get('speech_segments')} breath groups ({s.get('speech_hours', 0):.2f} h), "
                  f"{s.get('tts_utterances')} TTS utterances; output {r['out_bytes'] / 2**30:.2f} GiB", flush=True)
    finally:
        shutil.rmtree(root, ignore_errors=True)


if __name__ == "__main__":
    main()
