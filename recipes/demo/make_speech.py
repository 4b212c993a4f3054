"""Build the offline spontaneous-speech half of the demo corpus (LJSpeech layout).

    .venv/bin/python recipes/demo/make_speech.py --out data/demo/speech --hours 2 --seed 0 [--jobs 1]

Writes <out>/wavs/<id>.wav (22050 Hz mono PCM16), <out>/metadata.csv (`id|annotated text`),
<out>/annotations.jsonl (breath/filler/pause/phrase spans in seconds), <out>/heldout.txt
(50 sentences never used for training) and <out>/corpus.json (lineage, settings, totals).
Resumable: an utterance whose wav and parts/<id>.json exist is skipped; every write is
atomic, so an interrupted build just runs again with the same arguments.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from dataclasses import asdict

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from render import SR, assemble, synth_chunks  # noqa: E402
from spontaneous import SpontaneousConfig, plan_utterances  # noqa: E402
from teachers import DEFAULT_TEACHER, TEACHERS, Teacher, missing  # noqa: E402
from textsource import missing as text_missing  # noqa: E402
from textsource import split_sentences

from text2behaviour.core.audio import write_wav  # noqa: E402
from text2behaviour.core.io import ensure_dir, write_json_atomic, write_text_atomic  # noqa: E402

BATCH = 16  # utterances per teacher call (one festival process per batch)


def _render_batch(job: tuple) -> list[tuple[str, float]]:
    out, plans, teacher_name, seed = job
    todo = [p for p in plans if not _done(out, p.uid)]
    if not todo:
        return []
    chunks = synth_chunks(todo, Teacher(teacher_name), seed)
    res = []
    for plan, ch in zip(todo, chunks, strict=True):
        wav, ann = assemble(plan, ch, seed)
        ann["sentences"] = plan.sentences
        write_wav(os.path.join(out, "wavs", plan.uid + ".wav"), wav, SR)
        write_json_atomic(os.path.join(out, "parts", plan.uid + ".json"), ann, indent=None)
        res.append((plan.uid, ann["duration"]))
    return res


def _done(out: str, uid: str) -> bool:
    return os.path.exists(os.path.join(out, "parts", uid + ".json")) and os.path.exists(
        os.path.join(out, "wavs", uid + ".wav"))


def _duration(out: str, uid: str) -> float:
    with open(os.path.join(out, "parts", uid + ".json")) as f:
        return float(json.load(f)["duration"])


def build(out: str, hours: float, seed: int, jobs: int = 1, teacher: str = DEFAULT_TEACHER,
          cfg: SpontaneousConfig | None = None, max_utts: int | None = None, quiet: bool = False) -> dict:
    """Build (or resume) the corpus; returns the summary written to corpus.json."""
    cfg = cfg or SpontaneousConfig()
    for why in (missing(teacher), text_missing()):
        if why:
            raise SystemExit(f"error: {why}")
    ensure_dir(os.path.join(out, "wavs"))
    ensure_dir(os.path.join(out, "parts"))
    train, heldout = split_sentences(seed)
    write_text_atomic(os.path.join(out, "heldout.txt"), "\n".join(heldout) + "\n")
    goal_s = hours * 3600.0
    n_max = max_utts if max_utts is not None else int(goal_s / 1.0) + BATCH  # upper bound: >= 1 s each
    plans = plan_utterances(train, n_max, seed, cfg)
    batches = [plans[i:i + BATCH] for i in range(0, len(plans), BATCH)]
    t0 = time.perf_counter()
    total, kept, built_s = 0.0, [], 0.0
    pool = None
    if jobs > 1:
        import multiprocessing as mp

        pool = mp.get_context("spawn").Pool(jobs)
    try:
        b = 0
        while b < len(batches) and total < goal_s:
            group = batches[b:b + max(jobs, 1)]
            b += len(group)
            work = [(out, g, teacher, seed) for g in group]
            results = pool.map(_render_batch, work) if pool else [_render_batch(w) for w in work]
            built_s += sum(d for r in results for _, d in r)
            for g in group:
                for p in g:
                    if total >= goal_s:
                        break
                    total += _duration(out, p.uid)
                    kept.append(p.uid)
            if not quiet:
                el = time.perf_counter() - t0
                rate = built_s / el if el > 0 else 0.0
                eta = (goal_s - total) / rate if rate > 0 else float("nan")
                print(f"[{len(kept)} utts] {total / 60:6.1f}/{goal_s / 60:.1f} min audio  "
                      f"built {built_s / 60:.1f} min in {el:.0f}s ({rate:.1f}x real time)  eta {eta / 60:.1f} min",
                      flush=True)
    finally:
        if pool:
            pool.close()
            pool.join()
    elapsed = time.perf_counter() - t0
    _assemble(out, kept)
    summary = {
        "utterances": len(kept), "hours": round(total / 3600, 4), "requested_hours": hours, "seed": seed,
        "teacher": teacher, "apt_packages": list(TEACHERS[teacher][2]), "sample_rate": SR,
        "text_source": "WordNet 3.0 example sentences (Debian wordnet-base), WordNet 3.0 licence",
        "spontaneous": asdict(cfg), "build_seconds_this_run": round(elapsed, 1),
        "built_audio_seconds_this_run": round(built_s, 1),
    }
    write_json_atomic(os.path.join(out, "corpus.json"), summary)
    return summary


def _assemble(out: str, uids: list[str]) -> None:
    meta, anns = [], []
    for uid in uids:
        with open(os.path.join(out, "parts", uid + ".json")) as f:
            ann = json.load(f)
        meta.append(f"{uid}|{ann['text']}")
        anns.append(json.dumps(ann, ensure_ascii=False))
    write_text_atomic(os.path.join(out, "metadata.csv"), "\n".join(meta) + "\n")
    write_text_atomic(os.path.join(out, "annotations.jsonl"), "\n".join(anns) + "\n")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", required=True)
    ap.add_argument("--hours", type=float, default=2.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--jobs", type=int, default=1)
    ap.add_argument("--teacher", default=DEFAULT_TEACHER, choices=sorted(TEACHERS))
    ap.add_argument("--filler-rate", type=float, default=SpontaneousConfig.filler_rate)
    ap.add_argument("--breath-at-start", type=float, default=SpontaneousConfig.breath_at_start)
    ap.add_argument("--max-utts", type=int, default=None, help="stop after this many utterances")
    args = ap.parse_args()
    cfg = SpontaneousConfig(filler_rate=args.filler_rate, breath_at_start=args.breath_at_start)
    s = build(args.out, args.hours, args.seed, args.jobs, args.teacher, cfg, args.max_utts)
    print(f"done: {s['utterances']} utterances, {s['hours'] * 60:.1f} min of audio in {args.out} "
          f"({s['build_seconds_this_run']:.0f}s this run)")


if __name__ == "__main__":
    main()
