"""Public corpora in their published layouts -> prepared folders (used by `t2b prepare genea`
and `t2b prepare zeggs`; see recipes/genea2020 and recipes/zeggs).

GENEA 2020 / Trinity Speech-Gesture (one speaker, spontaneous monologue):
    CORPUS/.../Audio/Recording_001.wav        48 kHz speech
    CORPUS/.../Motion/Recording_001.bvh       60 fps motion
    CORPUS/.../Transcripts/Recording_001.json Google ASR JSON with word timings (or .tsv; a plain
                                              .txt is force-aligned with pocketsphinx)
-> OUT/gesture/  (t2b prepare gesture layout; pairs linked under OUT/pairs/)
   OUT/speech/   (breath groups of 1-12 s as an LJSpeech-layout corpus, tts.corpus)
   OUT/tts/      (t2b prepare tts layout of OUT/speech, unless tts=False)

ZEGGS-style (Ubisoft ZeroEGGS): NAME.bvh + NAME.wav side by side, the style label in the name
(`001_Neutral_0_x_1_0`: label "Neutral") -> t2b prepare gesture layout whose manifest lines
carry `style_label`, plus styles.json (clips and frames per label).
"""

from __future__ import annotations

import json
import os
import re
import shutil
from pathlib import Path
from typing import Any, Callable

from text2behaviour.core.errors import InputError
from text2behaviour.core.io import atomic_path, ensure_dir, write_json_atomic

__all__ = ["find_genea", "prepare_genea", "find_recordings", "prepare_recordings", "zeggs_label", "prepare_zeggs",
           "ZEGGS_LABEL"]

ZEGGS_LABEL = r"^\d+_([A-Za-z]+)_"
TRANSCRIPTS = (".json", ".tsv", ".txt")  # word-timed, word-timed, plain (force-aligned): tts.corpus.recording_words


def _subdir(root: Path, name: str) -> Path | None:
    found = sorted(p for p in root.rglob("*") if p.is_dir() and p.name.lower() == name)
    return found[0] if found else None


def find_genea(corpus: str | os.PathLike) -> list[dict[str, Any]]:
    """Recordings {id, wav, bvh | None, transcript | None} of a GENEA 2020 style corpus."""
    root = Path(corpus)
    if not root.is_dir():
        raise InputError(f"{root}: corpus folder not found")
    audio = _subdir(root, "audio")
    if audio is None:
        raise InputError(f"{root}: no Audio/ folder (GENEA 2020 layout: Audio/, Motion/, Transcripts/)")
    motion, trans = _subdir(root, "motion"), _subdir(root, "transcripts")
    recs = []
    for w in sorted(audio.glob("*.wav")):
        b = motion / f"{w.stem}.bvh" if motion else None
        t = next((trans / f"{w.stem}{s}" for s in TRANSCRIPTS if trans and (trans / f"{w.stem}{s}").is_file()), None)
        recs.append({"id": w.stem, "wav": str(w), "bvh": str(b) if b and b.is_file() else None,
                     "transcript": str(t) if t else None})
    if not recs:
        raise InputError(f"{audio}: no .wav files")
    return recs


def find_recordings(corpus: str | os.PathLike) -> list[dict[str, Any]]:
    """Recordings {id, wav, transcript} of a flat folder: NAME.wav beside NAME.json / NAME.tsv
    (word timings) or NAME.txt (plain text, force-aligned)."""
    root = Path(corpus)
    if not root.is_dir():
        raise InputError(f"{root}: corpus folder not found")
    recs = []
    for w in sorted(root.glob("*.wav")):
        t = next((w.with_suffix(s) for s in TRANSCRIPTS if w.with_suffix(s).is_file()), None)
        if t is None:
            raise InputError(f"{w}: no transcript {w.stem}.json, .tsv or .txt beside it")
        recs.append({"id": w.stem, "wav": str(w), "transcript": str(t)})
    if not recs:
        raise InputError(f"{root}: no .wav files")
    return recs


def prepare_recordings(corpus: str | os.PathLike, out_dir: str | os.PathLike, tts: bool = True, workers: int = 1,
                       log: Callable[[str], None] | None = None) -> dict[str, Any]:
    """Flat folder of long recordings -> OUT/speech (breath groups) and OUT/tts (find_recordings)."""
    from text2behaviour.tts.corpus import prepare_spontaneous

    out = ensure_dir(out_dir)
    sp = prepare_spontaneous(find_recordings(corpus), out / "speech", workers=workers, log=log)
    summary: dict[str, Any] = {"recordings": sp["recordings"], "speech_segments": sp["segments"],
                               "speech_hours": sp["hours"]}
    if tts and sp["segments"]:
        from text2behaviour.tts.data import prepare

        st = prepare(out / "speech", out / "tts", jobs=workers, log=log)
        summary["tts_utterances"], summary["tts_skipped"] = st["utterances"], st["skipped"]
    write_json_atomic(out / "summary.json", summary)
    return summary


def _link(src: Path, dst: Path) -> None:
    if dst.exists() or dst.is_symlink():
        dst.unlink()
    try:
        dst.symlink_to(src.resolve())
    except OSError:
        shutil.copyfile(src, dst)


def prepare_genea(corpus: str | os.PathLike, out_dir: str | os.PathLike, gesture_cfg=None, tts: bool = True,
                  workers: int = 1, log: Callable[[str], None] | None = None) -> dict[str, Any]:
    """GENEA 2020 corpus -> OUT/gesture, OUT/speech, OUT/tts (see module docstring)."""
    from text2behaviour.gesture.data import prepare_gesture
    from text2behaviour.tts.corpus import prepare_spontaneous

    recs = find_genea(corpus)
    out = ensure_dir(out_dir)
    summary: dict[str, Any] = {"recordings": len(recs)}
    paired = [r for r in recs if r["bvh"]]
    if paired:
        pairs = ensure_dir(out / "pairs")
        for r in paired:
            _link(Path(r["bvh"]), pairs / f"{r['id']}.bvh")
            _link(Path(r["wav"]), pairs / f"{r['id']}.wav")
        manifest = prepare_gesture(pairs, out / "gesture", gesture_cfg, log=log)
        summary["gesture_clips"] = sum(1 for _ in open(manifest, encoding="utf-8"))
    timed = [r for r in recs if r["transcript"]]
    if timed:
        sp = prepare_spontaneous(timed, out / "speech", workers=workers, log=log)
        summary["speech_segments"], summary["speech_hours"] = sp["segments"], sp["hours"]
        if tts and sp["segments"]:
            from text2behaviour.tts.data import prepare

            st = prepare(out / "speech", out / "tts", jobs=workers, log=log)
            summary["tts_utterances"], summary["tts_skipped"] = st["utterances"], st["skipped"]
    if not paired and not timed:
        raise InputError(f"{corpus}: no recording has a Motion/*.bvh or a Transcripts/*.json beside its audio")
    write_json_atomic(out / "summary.json", summary)
    return summary


def zeggs_label(stem: str, pattern: str = ZEGGS_LABEL) -> str:
    """Style label of a ZEGGS file name ('001_Neutral_0_x_1_0' -> 'Neutral')."""
    m = re.search(pattern, stem)
    if not m:
        raise InputError(f"{stem}: file name has no style label matching {pattern!r} (e.g. 001_Neutral_0_x_1_0)")
    return m.group(1)


def prepare_zeggs(corpus: str | os.PathLike, out_dir: str | os.PathLike, gesture_cfg=None,
                  pattern: str = ZEGGS_LABEL, log: Callable[[str], None] | None = None) -> dict[str, Any]:
    """ZEGGS-style corpus -> t2b prepare gesture layout with style labels (module docstring)."""
    from text2behaviour.gesture.data import find_pairs, prepare_gesture

    labels = {b.stem: zeggs_label(b.stem, pattern) for b, _ in find_pairs(corpus)}  # fail before any work
    manifest = prepare_gesture(corpus, out_dir, gesture_cfg, log=log)
    styles: dict[str, dict[str, int]] = {}
    with atomic_path(manifest, suffix=".jsonl") as tmp, open(tmp, "w", encoding="utf-8") as dst, \
            open(manifest, encoding="utf-8") as src:
        for line in src:
            rec = json.loads(line)
            rec["style_label"] = lab = labels[Path(rec["bvh"]).stem]
            s = styles.setdefault(lab, {"clips": 0, "frames": 0})
            s["clips"] += 1
            s["frames"] += rec["frames"]
            dst.write(json.dumps(rec) + "\n")
    write_json_atomic(Path(out_dir) / "styles.json", styles)
    return {"clips": sum(s["clips"] for s in styles.values()), "styles": styles}
