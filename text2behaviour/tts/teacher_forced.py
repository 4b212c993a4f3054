"""Ground-truth-aligned TTS mels for vocoder fine-tuning (`t2b prepare vocoder-pairs`).

A vocoder trained on mels analysed from real audio meets, at synthesis time, the TTS's own
predicted mels, which are smoother and slightly off. Fine-tuning it on (predicted mel, real
audio) pairs closes that gap. The predicted mels must line up with the recordings frame for
frame, so the TTS runs teacher-forced on the corpus:

- the non-attentive model ("durations" arch) takes its durations from its own aligner's
  monotonic alignment of the real mel (with the same Gaussian prior as in training), then
  decodes them in parallel: the mel it would predict given the true timing;
- the attention model is teacher-forced frame by frame, as in training, one utterance at a
  time (its postnet is not masked, so padding for batch-mates would change the last frames).

Writes OUT/NAME.npy (n_mels, T) natural-log mel, exactly the recording's T frames, beside
OUT/NAME.wav (a copy of the recording), which is the "pairs" layout of vocoder/data.py, and
OUT/pairs.json (model, counts, mean L1 between predicted and real mel). Resumable: a NAME
whose .npy and .wav both exist is skipped. Every file is written atomically.
"""

from __future__ import annotations

import os
import shutil
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from text2behaviour.core.errors import InputError
from text2behaviour.core.io import atomic_path, ensure_dir, write_json_atomic
from text2behaviour.tts.data import TTSDataset

__all__ = ["write_vocoder_pairs"]

DEFAULT_PRIOR_SIGMA = 0.1  # LossConfig.align_prior_sigma of the recipes


def _corpus_wav(corpus: Path, uid: str) -> Path:
    for p in (corpus / "wavs" / f"{uid}.wav", corpus / f"{uid}.wav"):
        if p.is_file():
            return p
    raise InputError(f"{corpus}: no wavs/{uid}.wav for utterance {uid} of the prepared folder")


def _save(path: Path, arr: np.ndarray) -> None:
    with atomic_path(path, suffix=".npy") as tmp:
        np.save(tmp, arr)


def _copy(src: Path, dst: Path) -> None:
    with atomic_path(dst, suffix=dst.suffix) as tmp:
        shutil.copyfile(src, tmp)


def write_vocoder_pairs(tts, prepared: str | os.PathLike, corpus: str | os.PathLike, out: str | os.PathLike,
                        batch_size: int = 8, limit: int | None = None, prior_sigma: float = DEFAULT_PRIOR_SIGMA,
                        log: Callable[[str], None] | None = None) -> dict[str, Any]:
    """Teacher-forced mels of `tts` (a tts.inference.TTS) for every utterance of the prepared
    folder (`t2b prepare tts`), paired with its recording from `corpus`. Returns the summary."""
    import torch

    from text2behaviour.tts.losses import alignment_log_prior

    if batch_size < 1:
        raise InputError(f"batch size must be >= 1, got {batch_size}")
    if tts.engine != "torch":
        raise InputError("teacher forcing runs the torch model: load it with TTS.from_artifact(path, engine='torch')")
    ds = TTSDataset(prepared, max_frames=10**9, max_tokens=10**9)
    ds.melspec.check_compatible(tts.melspec, str(prepared), "TTS model")
    if getattr(tts.model.cfg, "pitch", False) and not ds.has_pitch:
        raise InputError(f"{prepared}: the TTS model is given the pitch; prepare the folder with pitch "
                         "(`t2b prepare tts` without --no-pitch writes pitch/)")
    corpus, out = Path(corpus), ensure_dir(out)
    order = ds.order if limit is None else sorted(range(min(limit, len(ds))), key=lambda i: ds.items[i]["frames"])
    todo = [i for i in order if not ((out / f"{ds.items[i]['id']}.npy").is_file()
                                     and (out / f"{ds.items[i]['id']}.wav").is_file())]
    wavs = {i: _corpus_wav(corpus, ds.items[i]["id"]) for i in todo}  # every recording found before any work
    dev = tts.device
    durations = tts.arch.name == "durations"
    if not durations:  # its postnet sees frames past an utterance's end: batch-mates would change them
        batch_size = 1
    r = tts.config.r
    n_mels = tts.melspec.n_mels
    mean = torch.from_numpy(tts._mean if tts._mean is not None else np.zeros((n_mels, 1), np.float32)).to(dev)
    std = torch.from_numpy(tts._std if tts._std is not None else np.ones((n_mels, 1), np.float32)).to(dev)
    floor = float(np.log(tts.melspec.log_floor))
    l1_sum, l1_frames = 0.0, 0
    for start in range(0, len(todo), batch_size):
        idx = todo[start : start + batch_size]
        real = [np.load(ds.root / ds.items[i]["mel"]).astype(np.float32) for i in idx]
        ids = [tts.symbols.encode(ds.items[i]["tokens"]) for i in idx]
        n, t = max(len(x) for x in ids), -(-max(m.shape[1] for m in real) // r) * r
        tok = torch.zeros(len(idx), n, dtype=torch.long)
        mels = torch.full((len(idx), tts.melspec.n_mels, t), floor)
        pos = torch.zeros(len(idx), n)
        for k, (x, m) in enumerate(zip(ids, real, strict=True)):
            tok[k, : len(x)] = torch.tensor(x)
            mels[k, :, : m.shape[1]] = torch.from_numpy(m)
            pos[k, : len(x)] = torch.from_numpy(ds.positions[idx[k]])
        pitch = voiced = None
        if getattr(tts.model.cfg, "pitch", False):  # the measured pitch, as in training (TTSDataset.collate)
            pitch, voiced = torch.zeros(len(idx), t), torch.zeros(len(idx), t)
            for k, i in enumerate(idx):
                p, v = ds.pitch(i)
                pitch[k, : len(p)], voiced[k, : len(v)] = torch.from_numpy(p), torch.from_numpy(v)
            pitch, voiced = pitch.to(dev), voiced.to(dev)
        tok_lens = torch.tensor([len(x) for x in ids])
        mel_lens = torch.tensor([m.shape[1] for m in real])
        tok, tok_lens, mel_lens = tok.to(dev), tok_lens.to(dev), mel_lens.to(dev)
        x = (mels.to(dev) - mean) / std
        with torch.no_grad():
            if durations:
                prior = (alignment_log_prior(pos.to(dev), mel_lens, t, prior_sigma) if prior_sigma > 0 else None)
                pred = tts.model(tok, tok_lens, x, mel_lens, log_prior=prior, pitch=pitch, voiced=voiced)["mel_post"]
            else:
                pred = tts.model(tok, tok_lens, x)["mel_post"]
        pred = tts.denormalize(pred).cpu().numpy()
        for k, i in enumerate(idx):
            uid, frames = ds.items[i]["id"], real[k].shape[1]
            p = np.ascontiguousarray(pred[k, :, :frames], dtype=np.float32)
            l1_sum += float(np.abs(p - real[k]).sum()) / p.shape[0]
            l1_frames += frames
            _copy(wavs[i], out / f"{uid}.wav")
            _save(out / f"{uid}.npy", p)  # last: the resume marker
        if log:
            log(f"[{min(start + batch_size, len(todo))}/{len(todo)}] teacher-forced mels")
    summary = {"model": str(getattr(tts, "path", "")), "arch": tts.arch.name, "prepared": str(prepared),
               "corpus": str(corpus), "written": len(todo), "skipped_existing": len(order) - len(todo),
               "pairs": len(order), "prior_sigma": prior_sigma if durations else None,
               "mel_l1": l1_sum / l1_frames if l1_frames else None, "melspec": tts.melspec.to_dict()}
    write_json_atomic(out / "pairs.json", summary)
    return summary
