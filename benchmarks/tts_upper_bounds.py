"""Where does the TTS lose naturalness? Dithered Distill-MOS along the chain from the teacher's
own mel to free-running synthesis, on the same utterances of a prepared corpus, through the
same Griffin-Lim (the artifact's MelSpec, 32 iterations):

    nice -n 10 env OMP_NUM_THREADS=1 .venv/bin/python benchmarks/tts_upper_bounds.py \
        --model text2behaviour/assets/models/tts-demo.safetensors --data data/demo/tts-prep-256 [--n 12]

Rows (each a DurationTacotron forward in the model's own code, torch engine):
- teacher mel: the prepared (natural-log) mel of the recording, Griffin-Lim only;
- teacher-forced: the model given the aligner's durations and the measured pitch (per token,
  and per frame with model.pitch_frames) of the recording (its training forward, eval mode);
- predicted pitch: the aligner's durations, the model's own pitch (and contour);
- free running: `infer` (predicted durations and pitch), as `t2b tts` speaks the text.
The utterances are the corpus's last --n (by manifest order); the model may have trained on them,
which is what an upper bound wants: the gaps between rows say which part loses most.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--model", required=True)
    ap.add_argument("--data", required=True)
    ap.add_argument("--n", type=int, default=12)
    ap.add_argument("--json", default=None)
    a = ap.parse_args()
    import torch

    from text2behaviour.evaluation import mos
    from text2behaviour.tts.data import TTSDataset
    from text2behaviour.tts.inference import TTS
    from text2behaviour.tts.layers import sequence_mask, token_pitch
    from text2behaviour.vocoder import load_vocoder

    mos.require("tts_upper_bounds.py")
    t0 = time.perf_counter()
    tts = TTS.from_artifact(a.model, engine="torch")
    model = tts.model.eval()
    ds = TTSDataset(a.data)
    if ds.melspec.to_dict() != tts.melspec.to_dict():
        sys.exit(f"error: {a.data} was prepared with another MelSpec than {a.model}'s")
    voc = load_vocoder("griffinlim", melspec=tts.melspec)
    idx = list(range(len(ds)))[-a.n:]
    batch = ds.collate(idx, 1)
    rows: dict[str, list] = {"teacher mel": [], "teacher-forced": [], "predicted pitch": [], "free running": []}
    c = model.cfg
    from text2behaviour.tts.losses import alignment_log_prior

    with torch.no_grad():
        kw = {"pitch": batch["pitch"], "voiced": batch["voiced"]} if c.pitch else {}
        # the aligner's prior as training has it (the recipes' align_prior_sigma 0.1)
        prior = alignment_log_prior(batch["token_pos"], batch["mel_lens"], batch["mels"].shape[2], 0.1)
        out = model(batch["ids"], batch["token_lens"], batch["mels"], batch["mel_lens"], log_prior=prior, **kw)
        memory = model.encode(batch["ids"], batch["token_lens"])
        mask = sequence_mask(batch["token_lens"], batch["ids"].shape[1])
        if c.pitch:
            memory = model.add_pitch(memory, model.predict_pitch(memory, mask), mask)
        pred_mel = model.postnet_residual(*model.decode(memory, out["durations"], batch["mels"].shape[2])[:2])
        if c.pitch:  # (kept for a check: the teacher-forced pitch is the measured one)
            assert torch.allclose(out["pitch_target"], token_pitch(batch["pitch"], batch["voiced"], out["alignment"])
                                  * mask)
    for k, i in enumerate(idx):
        t = int(batch["mel_lens"][k])
        rows["teacher mel"].append(ds.mel(i)[:, :t] * ds.std + ds.mean)
        rows["teacher-forced"].append(tts.denormalize(out["mel_post"][k, :, :t].numpy()))
        rows["predicted pitch"].append(tts.denormalize(pred_mel[k, :, :t].numpy()))
        free = tts.decode([ds.ids[i]])[0]
        rows["free running"].append(np.asarray(free.mel))  # DecodedChunk.mel is the natural-log mel
    sr = tts.melspec.sample_rate
    res = {}
    for name, mels in rows.items():
        scores = [mos.score(voc.vocode_numpy(m.astype(np.float32)), sr) for m in mels]
        res[name] = {"mos": float(np.mean(scores)), "sem": float(np.std(scores) / np.sqrt(len(scores)))}
    print(f"{a.model}; {len(idx)} utterances of {a.data}; {time.perf_counter() - t0:.0f} s")
    print("| mel | Distill-MOS (dithered) |\n|---|---|")
    for name, r in res.items():
        print(f"| {name} | {r['mos']:.2f} ± {r['sem']:.2f} |")
    if a.json:
        with open(a.json, "w") as f:
            json.dump({"model": a.model, "data": a.data, "ids": [ds.items[i]["id"] for i in idx], "rows": res}, f,
                      indent=1)


if __name__ == "__main__":
    main()
