"""FGD of the gesture model on unseen speech against natural (corpus) motion, with its speech timing
as shipped, with other timings, and without one: issue 30's "FGD no worse than today's model's".

    nice -n 5 env OMP_NUM_THREADS=1 .venv/bin/python benchmarks/gesture_fgd.py \
        [--model gesture.safetensors] [--corpus data/demo/gesture] [--speech data/demo/speech] \
        [--heldout data/demo/gesture-heldout.txt] [--unseen 20] [--seeds 0,101] \
        [--timing NAME=GAIN[,voicing=V][,center=C] ...] [--smoothing S] [--work /tmp/t2b-fgd] [--json out.json]

An FGD autoencoder (`t2b train fgd`, 3 000 steps) is trained on the first 200 corpus clips and the
next 60 are the reference; the model samples the first --unseen held-out utterances (speech no
gesture training saw) twice per seed set, as each timing variant: "shipped" (the artifact's), "none"
(timing 0) and each --timing (the artifact's timing with that gain and, if given, voicing and
centre). One FGD per variant and seed set (FGD on ~300 chunks of 56 features is noisy: compare the
variants within a seed set, and across seed sets for the spread). Every figure through `t2b
evaluate gesture` (evaluation/gesture_report.py).
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "benchmarks"))
from _common import add_gesture_data_args  # noqa: E402

T2B = str(Path(sys.executable).with_name("t2b"))


def _variant(base, spec: str):
    name, _, rest = spec.partition("=")
    gain, *opts = rest.split(",")
    kw = {"gain": float(gain)}
    for o in opts:
        k, _, v = o.partition("=")
        if k not in ("voicing", "center"):
            sys.exit(f"error: --timing {spec}: unknown option {k!r} (voicing, center)")
        kw[k] = float(v)
    return name, replace(base, **kw)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    add_gesture_data_args(ap)
    ap.add_argument("--seeds", default="0,101", help="seed offsets: one sample set each")
    ap.add_argument("--timing", action="append", default=[], help="NAME=GAIN[,voicing=V][,center=C]")
    ap.add_argument("--smoothing", type=float, default=None, help="output smoothing, frames (default: the package's)")
    ap.add_argument("--work", default="/tmp/t2b-fgd")
    ap.add_argument("--json", default=None)
    a = ap.parse_args()
    from text2behaviour.core.audio import read_audio
    from text2behaviour.core.model_lookup import find_model
    from text2behaviour.gesture.bvh import write_bvh
    from text2behaviour.gesture.inference import GestureModel

    work = Path(a.work)
    corpus = sorted(Path(a.corpus).glob("*.bvh"))
    if len(corpus) < 260:
        sys.exit(f"error: {a.corpus}: {len(corpus)} clips, 260 needed (200 to train the FGD model, 60 reference)")
    for name, files in (("train", corpus[:200]), ("ref", corpus[200:260])):
        (work / name).mkdir(parents=True, exist_ok=True)
        for b in files:
            shutil.copy(b, work / name / b.name)
    fgd = work / "fgd.safetensors"
    if not fgd.is_file():
        subprocess.run([T2B, "train", "fgd", "--data", str(work / "train"), "--run", str(work / "fgd-run"),
                        "--set", "train.max_steps=3000"], check=True, capture_output=True)
        subprocess.run([T2B, "export", str(work / "fgd-run"), "-o", str(fgd)], check=True, capture_output=True)
    model = a.model or str(find_model("gesture"))
    g = GestureModel.from_artifact(model)
    base = g.timing
    variants = {"shipped": base, "none": None}
    if base is not None:
        variants.update(_variant(base, s) for s in a.timing)
    ids = [ln.strip() for ln in Path(a.heldout).read_text().splitlines() if ln.strip()][: a.unseen]
    recs = [read_audio(Path(a.speech) / "wavs" / f"{i}.wav") for i in ids]
    out: dict[str, list[float]] = {}
    smooth = {} if a.smoothing is None else {"smoothing": a.smoothing}
    for off in (int(s) for s in a.seeds.split(",")):
        dirs = []
        for name, timing in variants.items():
            d = work / f"{name}-{off}"
            shutil.rmtree(d, ignore_errors=True)
            d.mkdir(parents=True)
            g.timing = timing
            for k, (w, sr) in enumerate(recs):
                for s, x in enumerate(g.sample(w, sr, seed=2 * k + off, n_samples=2, **smooth)):
                    write_bvh(d / f"{ids[k]}_{s}.bvh", g.to_bvh(x))
            dirs.append(d)
        rep = work / f"report-{off}"
        subprocess.run([T2B, "evaluate", "gesture", "--ref", str(work / "ref"), *[x for d in dirs for x in
                        ("--sys", str(d))], "--fgd", str(fgd), "-o", str(rep)], check=True, capture_output=True)
        sets = json.loads((rep / "report.json").read_text())["systems"]
        for name in variants:
            out.setdefault(name, []).append(float(sets[f"{name}-{off}"]["fgd"]))
    print(f"model {model}; {len(ids)} unseen utterances x 2 samples per seed set; reference: 60 corpus clips")
    print("| timing | FGD per seed set |\n|---|---|")
    for name, v in out.items():
        print(f"| {name} | {' / '.join(f'{x:.0f}' for x in v)} |")
    if a.json:
        Path(a.json).write_text(json.dumps({"model": Path(model).name, "fgd": out}, indent=1))


if __name__ == "__main__":
    main()
