"""Mel-only inference real-time factor on 10 fixed sentences (untrained weights unless --model).

    .venv/bin/python benchmarks/tts_inference.py [--model tts.safetensors] [--threads 2] [--preset small]

RTF = compute seconds / seconds of audio produced (lower is faster; < 1 is faster than real
time). An untrained model stops at its length cap or at random; the cost per decoder step is
the same as a trained model's, so the RTF is representative, the output is not.
"""

import argparse
import time
import warnings

import torch

from text2behaviour.core.features import MelSpec
from text2behaviour.tts.inference import TTS
from text2behaviour.tts.model import Tacotron, TacotronConfig
from text2behaviour.tts.text.symbols import default_symbols

SENTENCES = [
    "The birch canoe slid on the smooth planks.",
    "Glue the sheet to the dark blue background.",
    "It's easy to tell the depth of a well.",
    "These days a chicken leg is a rare dish.",
    "Rice is often served in round bowls.",
    "So [breath] uh, I think that's, um, right.",
    "The juice of lemons makes fine punch.",
    "The box was thrown beside the parked truck.",
    "Well, um, we went home early [breath] because it was raining.",
    "Four hours of steady work faced us.",
]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--model")
    ap.add_argument("--preset", default="small")
    ap.add_argument("--threads", type=int, default=2)
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    warnings.simplefilter("ignore")
    if a.model:
        tts = TTS.from_artifact(a.model)
    else:
        torch.manual_seed(0)
        syms = default_symbols()
        cfg = TacotronConfig.preset(a.preset, n_symbols=len(syms))
        tts = TTS.from_model(Tacotron(cfg), cfg, syms, MelSpec())
        tts.inference.max_frames_per_token = 8.0  # ~speech rate, so untrained runs have realistic lengths
    tts.synthesize("warm up.")
    for batched in (False, True):
        t0 = time.perf_counter()
        if batched:
            out = tts.synthesize(" ".join(SENTENCES))  # one call: sentences decoded in batches
            dur = out.duration_s
        else:
            dur = sum(tts.synthesize(s).duration_s for s in SENTENCES)
        el = time.perf_counter() - t0
        print(f"{'batched (one call)' if batched else 'one sentence per call'}: {el:.2f} s for {dur:.1f} s of audio, "
              f"RTF {el / dur:.3f}")


if __name__ == "__main__":
    main()
