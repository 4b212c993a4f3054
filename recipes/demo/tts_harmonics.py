"""Set a TTS artifact's Griffin-Lim harmonic sharpening (core/harmonics.py) in its metadata.

    .venv/bin/python recipes/demo/tts_harmonics.py --model text2behaviour/assets/models/tts-demo.safetensors \
        --harmonics on [--out OTHER.safetensors]

The sharpening gives a voiced frame's magnitude its harmonics back before Griffin-Lim; whether a
voice gains by it is measured (benchmarks/voice_quality.py with `;harmonics=off` beside the same
artifact, docs/vocoder.md "Harmonic sharpening"), so each voice's artifact says it
(`griffinlim.harmonics`; the Synthesizer reads it). The tensors are copied unchanged (their
SHA-256 is checked before and after).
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
    ap.add_argument("--out", type=Path, default=None, help="default: rewrite --model in place (atomically)")
    a = ap.parse_args(argv)
    out = a.out or a.model
    digest = write_meta_field(a.model, out, "griffinlim", {"harmonics": a.harmonics == "on"}, kind="tts")
    print(f"wrote {out}: griffinlim.harmonics {a.harmonics} (tensors unchanged, sha256 {digest})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
