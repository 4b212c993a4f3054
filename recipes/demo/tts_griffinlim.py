"""Set the Griffin-Lim options a TTS voice asks for (its artifact's `griffinlim` metadata).

    .venv/bin/python recipes/demo/tts_griffinlim.py --model text2behaviour/assets/models/tts-demo.safetensors \
        --harmonics on [--init harmonic] [--iters 48] [--out OTHER.safetensors]

--harmonics: core/harmonics.py's sharpening of the voiced frames before Griffin-Lim; --init
harmonic: its phase retrieval starts from harmonics that run on from frame to frame
(core/harmonics.harmonic_phase) instead of random phases; --iters: its iterations (default:
GriffinLimConfig's). Whether a voice gains by them is measured
(benchmarks/voice_quality.py with `;harmonics=on|off;n_iter=N` beside the same artifact,
docs/vocoder.md "Harmonic sharpening"), so each voice's artifact says it; the Synthesizer
reads it. The tensors are copied unchanged (their SHA-256 is checked before and after).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from calibrate_style import write_meta_field  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--model", type=Path, required=True)
    ap.add_argument("--harmonics", choices=["on", "off"], required=True)
    ap.add_argument("--init", choices=["random", "harmonic"], default=None, help="Griffin-Lim's initial phase")
    ap.add_argument("--iters", type=int, default=None, help="Griffin-Lim iterations for this voice")
    ap.add_argument("--out", type=Path, default=None, help="default: rewrite --model in place (atomically)")
    a = ap.parse_args(argv)
    out = a.out or a.model
    value = {"harmonics": a.harmonics == "on", **({} if a.iters is None else {"n_iter": a.iters}),
             **({} if a.init is None else {"init": a.init})}
    digest = write_meta_field(a.model, out, "griffinlim", value, kind="tts")
    print(f"wrote {out}: griffinlim {value} (tensors unchanged, sha256 {digest})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
