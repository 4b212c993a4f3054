"""Procedural, speech-synchronous gesture for the demo corpus (the motion half; see MOTION.md).

    .venv/bin/python recipes/demo/make_motion.py --speech data/demo/speech --out data/demo/gesture \
        --fps 20 --seed 0

reads <speech>/wavs/<id>.wav (ids from metadata.csv, else every wav), <speech>/annotations.jsonl
when present, and writes <out>/<id>.bvh, <out>/<id>.wav (hard link, else copy) and
<out>/styles.jsonl (one record per utterance: style controls used, realised style figures).
Resumable: utterances with a BVH, a wav and a styles record are skipped. Every output is
written atomically; the styles record is written last, so a crash never leaves a half pair
counted as done. Each utterance's motion depends only on (seed, id, wav, fps).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import time
import zlib
from pathlib import Path

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import numpy as np  # noqa: E402
from motion.generator import generate_from_prosody  # noqa: E402
from motion.measure import jerk, onset_sync, realised_style  # noqa: E402
from motion.plan import CONTROLS, Style  # noqa: E402
from motion.prosody import Events, analyse, read_annotations  # noqa: E402

from text2behaviour.core.audio import read_audio  # noqa: E402
from text2behaviour.core.errors import InputError, T2BError  # noqa: E402
from text2behaviour.core.io import atomic_path, ensure_dir, write_text_atomic  # noqa: E402
from text2behaviour.gesture.bvh import read_bvh, write_bvh  # noqa: E402


def utterance_seed(seed: int, uid: str) -> int:
    """Seed of one utterance: independent of processing order and of the other utterances."""
    return int(np.random.SeedSequence([seed, zlib.crc32(uid.encode("utf-8"))]).generate_state(1)[0])


def list_utterances(speech: Path) -> list[str]:
    wavs = speech / "wavs"
    if not wavs.is_dir():
        raise InputError(f"{speech}: no wavs/ folder (expected an LJSpeech-style corpus)")
    meta = speech / "metadata.csv"
    if meta.is_file():
        ids = [ln.split("|", 1)[0].strip() for ln in meta.read_text(encoding="utf-8").splitlines() if ln.strip()]
    else:
        ids = sorted(p.stem for p in wavs.glob("*.wav"))
    missing = [i for i in ids if not (wavs / f"{i}.wav").is_file()]
    if missing:
        raise InputError(f"{meta}: {len(missing)} ids without a wav, first {missing[0]!r}")
    return ids


def link_or_copy(src: Path, dst: Path) -> None:
    with atomic_path(dst, suffix=".wav") as tmp:
        tmp.unlink(missing_ok=True)
        try:
            os.link(os.path.realpath(src), tmp)  # link the file itself, not a symlink to it
        except OSError:
            shutil.copyfile(src, tmp)


def make_one(uid: str, wav_path: Path, out: Path, fps: float, seed: int, events: Events | None,
             style: Style | None = None) -> dict:
    """Generate, write and check one utterance; returns its styles.jsonl record."""
    wav, sr = read_audio(wav_path)
    pros = analyse(wav, sr, events)
    useed = utterance_seed(seed, uid)
    bvh, info = generate_from_prosody(pros, fps, style, useed, events)
    write_bvh(out / f"{uid}.bvh", bvh)
    link_or_copy(wav_path, out / f"{uid}.wav")
    back = read_bvh(out / f"{uid}.bvh")
    dur = wav.size / sr
    if back.n_frames != info["frames"] or abs(back.duration - dur) > 1.0 / fps:
        raise T2BError(f"{uid}: BVH lasts {back.duration:.3f} s, wav {dur:.3f} s (more than one frame apart)")
    sync = onset_sync(bvh, pros)
    return {"id": uid, "seed": useed, "fps": fps, "frames": bvh.n_frames, "duration_s": round(dur, 4),
            "style": info["style"], "requested_mean": info["requested_mean"], "segments": info["segments"],
            "realised": {k: round(v, 4) for k, v in realised_style(bvh).items()},
            "jerk_p99_m_s3": round(jerk(bvh), 2), "sync": {k: round(v, 4) for k, v in sync.items()},
            "beats": len(info["beats"]), "phrases": len(info["phrases"]), "annotated": events is not None}


def read_records(path: Path) -> dict[str, dict]:
    recs: dict[str, dict] = {}
    if path.is_file():
        for line in path.read_text(encoding="utf-8").splitlines():
            try:
                r = json.loads(line)
                recs[r["id"]] = r
            except (json.JSONDecodeError, KeyError, TypeError):
                continue  # a torn last line from an interrupted run: that utterance is redone
    return recs


def summary(recs: list[dict]) -> str:
    if not recs:
        return "no utterances"
    lines = [f"{len(recs)} utterances, {sum(r['duration_s'] for r in recs) / 3600:.3f} h"]
    for k in CONTROLS:
        req = np.array([r.get("requested_mean", r["style"])[k] for r in recs])
        got = np.array([r["realised"][k] for r in recs])
        c = np.corrcoef(req, got)[0, 1] if len(recs) > 2 and req.std() > 0 and got.std() > 0 else float("nan")
        lines.append(f"  {k:9s} requested {req.min():.2f}..{req.max():.2f} (sd {req.std():.2f})  realised "
                     f"{np.percentile(got, 5):8.2f}..{np.percentile(got, 95):8.2f} (5-95%)  corr {c:+.2f}")
    for k in ("hit_rate", "chance", "xcorr", "lag_s", "corr0"):
        v = [r["sync"][k] for r in recs if k in r["sync"]]
        if v:
            lines.append(f"  sync {k}: mean {np.mean(v):.3f}")
    sp = [(r["sync"]["speech_speed"], r["sync"]["silence_speed"]) for r in recs]
    lines.append(f"  hand speed speech / silence: {np.mean([a for a, _ in sp]):.1f} / "
                 f"{np.mean([b for _, b in sp]):.1f} cm/s")
    lines.append(f"  wrist jerk p99: median {np.median([r['jerk_p99_m_s3'] for r in recs]):.1f} m/s^3")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--speech", type=Path, default=Path("data/demo/speech"))
    ap.add_argument("--out", type=Path, default=Path("data/demo/gesture"))
    ap.add_argument("--fps", type=float, default=20.0, help="motion frame rate (20; 60 like real corpora)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--limit", type=int, default=0, help="only the first N utterances (0: all)")
    ap.add_argument("--holdout", type=int, default=0,
                    help="keep the last N utterances out of the motion corpus (unseen speech for evaluation; "
                         "their ids go to <out>/../<out name>-heldout.txt)")
    ap.add_argument("--style", default="", help="fix controls for every utterance, e.g. height=0.9,speed=0.2")
    ap.add_argument("--render", default="", help="also render <out>/<ID>.mp4 for this id (stick figure)")
    a = ap.parse_args(argv)
    try:
        ids = list_utterances(a.speech)
        if a.limit:
            ids = ids[: a.limit]
        out = ensure_dir(a.out)
        if a.holdout:
            ids, held = ids[: -a.holdout], ids[-a.holdout:]
            write_text_atomic(heldout_list(out), "".join(f"{i}\n" for i in held))
            for i in held:  # a pair left from a run without --holdout must not be trained on
                for ext in (".bvh", ".wav"):
                    (out / f"{i}{ext}").unlink(missing_ok=True)
        ann = read_annotations(a.speech / "annotations.jsonl")
        styles = out / "styles.jsonl"
        recs = {k: v for k, v in read_records(styles).items() if k in set(ids)}
        fixed = {}
        for item in filter(None, (s.strip() for s in a.style.split(","))):
            k, _, v = item.partition("=")
            if k not in CONTROLS:
                raise InputError(f"--style: unknown control {k!r} (use {', '.join(CONTROLS)})")
            fixed[k] = float(v)
        todo = [i for i in ids if not (i in recs and (out / f"{i}.bvh").is_file() and (out / f"{i}.wav").is_file())]
        print(f"{len(ids)} utterances, {len(ids) - len(todo)} done, {len(todo)} to make", file=sys.stderr)
        t0, audio_s = time.time(), 0.0
        for k, uid in enumerate(todo, start=1):
            style = None
            if fixed:
                style = Style.sample(np.random.default_rng(utterance_seed(a.seed, uid)))
                for c, v in fixed.items():
                    setattr(style, c, v)
            rec = make_one(uid, a.speech / "wavs" / f"{uid}.wav", out, a.fps, a.seed, ann.get(uid), style)
            with open(styles, "a", encoding="utf-8") as f:
                f.write(json.dumps(rec) + "\n")
            recs[uid] = rec
            audio_s += rec["duration_s"]
            el = time.time() - t0
            if k == len(todo) or k % 20 == 0 or k <= 3:
                eta = el / k * (len(todo) - k)
                print(f"[{k}/{len(todo)}] {uid}  {audio_s / max(el, 1e-9):.1f}x real time  eta {eta:.0f} s",
                      file=sys.stderr)
        keep = [recs[i] for i in ids if i in recs]
        write_text_atomic(styles, "".join(json.dumps(r) + "\n" for r in sorted(recs.values(), key=lambda r: r["id"])))
        print(summary(keep))
        if a.render:
            render(out, a.render)
    except T2BError as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    return 0


def heldout_list(out: Path) -> Path:
    """Where --holdout lists the held-out ids: beside the corpus folder (prepare reads it all)."""
    return out.parent / f"{out.name}-heldout.txt"


def render(out: Path, uid: str) -> Path:
    from text2behaviour.pipeline.render import render_stick_figure

    b = read_bvh(out / f"{uid}.bvh")
    return render_stick_figure(b.positions(), b.skeleton.parents, b.fps, out / f"{uid}.mp4", out / f"{uid}.wav",
                               title=uid)


if __name__ == "__main__":
    sys.exit(main())
