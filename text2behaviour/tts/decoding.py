"""Batched decoders of the TTS architectures: id sequences -> DecodedChunk per sequence.

`decode_attention` (Tacotron 2) runs the stopping policy described in tts/inference.py;
`decode_durations` (DurationTacotron) speaks each token for its predicted frames. The arch
registry (tts/archs.py) names the decoder of each architecture; TTS.decode batches and calls it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["DecodedChunk", "decode_attention", "decode_durations"]


@dataclass
class DecodedChunk:
    """One decoded id sequence: mel (n_mels, T) natural-log float32; alignment (S, L) over S
    decoder steps of r frames and the L ids (end symbol included); stopped: a proper stop;
    read: the index the monotone attention path reached; coverage: fraction of tokens (end
    symbol excluded) that were attended."""

    mel: np.ndarray
    alignment: np.ndarray
    stopped: bool
    read: int
    coverage: float

    @property
    def finished(self) -> bool:
        """Stopped properly with every token attended."""
        return bool(self.stopped and self.coverage == 1.0)


def _ids(tts, seqs: list[list[int]]):
    import torch

    lens = torch.tensor([len(s) for s in seqs])
    ids = torch.zeros(len(seqs), int(lens.max()), dtype=torch.long)
    for i, s in enumerate(seqs):
        ids[i, : len(s)] = torch.tensor(s)
    return ids.to(tts.device), lens


def _min_frames(tts, seqs: list[list[int]], ids):
    """(B, N) tensor of each token's minimum frames (TTS.min_frames; 1 where none, and padding), or None."""
    import torch

    per = [tts.min_frames(s) for s in seqs]
    if all(m is None for m in per):
        return None
    out = torch.ones(ids.shape, dtype=torch.float32)
    for i, m in enumerate(per):
        if m is not None:
            out[i, : len(m)] = torch.from_numpy(m)
    return out.to(ids.device)


def decode_durations(tts, seqs: list[list[int]], pace: float = 1.0) -> list[DecodedChunk]:
    """Duration-driven model: every token lasts its predicted frames (scaled by 1 / pace);
    the alignment is those durations and the chunk always stops. The numpy engine
    (tts/runtime.py) decodes the sequences one by one, the torch model as one padded batch."""
    if getattr(tts.model, "numpy", False):
        parts = [tts.model.infer(s, pace, min_frames=tts.min_frames(s)) for s in seqs]
        mels, durs = [tts.denormalize(tts.refine(m)) for m, _ in parts], [d for _, d in parts]
    else:
        ids, lens = _ids(tts, seqs)
        out = tts.model.infer(ids, lens.to(tts.device), pace, min_frames=_min_frames(tts, seqs, ids))
        durs = [out["durations"][i, : len(s)].long().cpu().numpy() for i, s in enumerate(seqs)]
        mel = out["mel_post"].cpu().numpy()  # each chunk's own frames refined alone, as the numpy engine does
        mels = [tts.denormalize(tts.refine(mel[i, :, : int(d.sum())])) for i, d in enumerate(durs)]
    res = []
    for s, m, d in zip(seqs, mels, durs, strict=True):
        t = int(d.sum())
        a = np.zeros((t, len(s)), dtype=np.float32)
        a[np.arange(t), np.repeat(np.arange(len(s)), d)] = 1.0
        res.append(DecodedChunk(mel=m.astype(np.float32, copy=False), alignment=a, stopped=True,
                                read=len(s) - 1,
                                coverage=float((d[:-1] > 0).mean()) if len(s) > 1 else 1.0))
    return res


def decode_durations_prefix(tts, seq: list[int], t_max: int, pace: float = 1.0) -> tuple[np.ndarray, int]:
    """Duration-driven model, one sequence: its first t_max mel frames (n_mels, <= t_max), natural
    log, decoded alone (DurationTacotron.infer's t_max), and the sequence's full frame count."""
    if getattr(tts.model, "numpy", False):
        mel, d = tts.model.infer(seq, pace, t_max=t_max, min_frames=tts.min_frames(seq))
        total = int(d.sum())
    else:
        ids, lens = _ids(tts, [seq])
        out = tts.model.infer(ids, lens.to(tts.device), pace, t_max=t_max, min_frames=_min_frames(tts, [seq], ids))
        mel, total = out["mel_post"][0].cpu().numpy(), int(out["mel_lens"][0])
    return tts.denormalize(tts.refine(mel[:, : min(t_max, total)])).astype(np.float32), total


def decode_attention(tts, seqs: list[list[int]], pace: float = 1.0) -> list[DecodedChunk]:
    """Attention model: free-running decoding with the stopping policy described in tts/inference.py
    (pace is ignored: TTS.synthesize time-scales the joined mel instead)."""
    import torch

    cfg, r, dev = tts.inference, tts.config.r, tts.device
    ids, lens = _ids(tts, seqs)
    memory = tts.model.encode(ids, lens)
    state = tts.model.init_state(memory, lens)
    caps = [math.ceil((cfg.max_frames_per_token * len(s) + cfg.cap_margin_frames) / r) for s in seqs]
    active = list(range(len(seqs)))
    frames: list[list] = [[] for _ in seqs]
    aligns: list[list] = [[] for _ in seqs]
    read = [0] * len(seqs)
    hold = [0] * len(seqs)
    stopped = [False] * len(seqs)
    prev = memory.new_zeros(len(seqs), tts.config.n_mels)
    step = 0
    while active:
        fr, gate, state = tts.model.decode_step(prev, state)
        w = state.weights
        pos = w.argmax(dim=1).tolist()
        p_gate = torch.sigmoid(gate).tolist()
        keep = []
        for row, i in enumerate(active):
            frames[i].append(fr[row])
            aligns[i].append(w[row, : len(seqs[i])])
            n = len(seqs[i])
            read[i] = max(read[i], pos[row])
            at_end = pos[row] >= n - 1 - cfg.end_tail
            read_ok = read[i] >= cfg.min_read * (n - 1)
            hold[i] = hold[i] + 1 if at_end else 0
            if read_ok and at_end and (p_gate[row] > cfg.gate_threshold or hold[i] >= cfg.end_hold_steps):
                stopped[i] = True
            elif step + 1 < caps[i]:
                keep.append(row)
        step += 1
        if len(keep) < len(active):
            sel = torch.tensor(keep, dtype=torch.long, device=dev)
            state = state.select(sel)
            fr = fr[sel]
            active = [active[k] for k in keep]
        prev = fr[:, -1]
    out = []
    for i in range(len(seqs)):
        mel = torch.cat(frames[i], dim=0).T.unsqueeze(0)  # (1, n_mels, S * r)
        mel = tts.denormalize(tts.model.postnet_residual(mel))[0]
        a = torch.stack(aligns[i]).cpu().numpy()
        hit = np.zeros(a.shape[1], dtype=bool)
        hit[a.argmax(axis=1)] = True
        attended = (a.sum(axis=0) >= cfg.attend_min) | hit
        out.append(DecodedChunk(mel=mel.cpu().numpy().astype(np.float32), alignment=a, stopped=stopped[i],
                                read=read[i], coverage=float(attended[:-1].mean()) if a.shape[1] > 1 else 1.0))
    return out
