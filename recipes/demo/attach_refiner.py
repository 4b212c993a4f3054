"""Attach a trained mel refiner to a TTS artifact (tts/refiner.py; trained by
benchmarks/mel_refiner_probe.py train on that TTS's `t2b prepare vocoder-pairs`).

    .venv/bin/python recipes/demo/attach_refiner.py --tts text2behaviour/assets/models/tts-demo.safetensors \
        --checkpoint runs/exp/refiner2/last.pt [--steps 4 | --times 0.1,0.3] [--half] [--out OTHER.safetensors]

The refiner's weights go in under `refiner.`, its config and how it was made into the metadata
field `refiner`; the TTS's own tensors and every other field are copied unchanged (checked after
writing) and the result is loaded once as a TTS. --half stores every float32 tensor, the TTS's
and the refiner's, as float16 (read back as float32: half the file; measured no loss on bdl,
docs/tts.md); the TTS's tensors are then checked equal to their float16 rounding. The refiner
must have been trained on this TTS's mels: its normalisation is the TTS corpus's band statistics.
"""

from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path

from text2behaviour.core.artifacts import read_artifact_metadata, save_artifact
from text2behaviour.tts.refiner import PREFIX, RefinerConfig, parse_times


def attach(tts: Path, checkpoint: Path, out: Path, steps: int = 4, half: bool = False, command: str = "",
           times: tuple[float, ...] | None = None) -> None:
    """Write `out` = `tts` + the refiner of `checkpoint` (the TTS's tensors checked unchanged)."""
    import torch
    from safetensors.torch import load_file

    from text2behaviour.tts.inference import TTS

    meta = read_artifact_metadata(tts, kind="tts")
    d = torch.load(checkpoint, map_location="cpu")
    n_mels = int(meta["config"]["n_mels"])
    cfg = RefinerConfig(n_mels=n_mels, channels=int(d["cfg"]["C"]), blocks=int(d["cfg"]["NB"]),
                        steps=len(times) if times else steps, times=times)

    def stored(v):
        return v.half() if half and v.dtype == torch.float32 else v.contiguous()

    # a refiner replaces one
    own = {k: stored(v) for k, v in load_file(str(tts)).items() if not k.startswith(PREFIX)}
    tensors = dict(own)
    tensors.update({PREFIX + k: stored(v) for k, v in d["net"].items()})
    rest = {k: v for k, v in meta.items() if k not in ("kind", "config", "refiner")}
    rest["refiner"] = cfg.to_meta(command=command, checkpoint=str(checkpoint), train_step=int(d["step"]),
                                  train_sigma=float(d["cfg"]["SIGMA"]), float16=half)
    save_artifact(out, tensors, "tts", meta["config"], **rest)
    written = load_file(str(out))
    if {k for k in written if not k.startswith(PREFIX)} != set(own) or not all(
            written[k].dtype == v.dtype and torch.equal(written[k], v) for k, v in own.items()):
        raise RuntimeError(f"{out}: the TTS's tensors changed while attaching the refiner")
    TTS.from_artifact(out)  # loads, the refiner with it


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--tts", type=Path, required=True)
    ap.add_argument("--checkpoint", type=Path, required=True, help="benchmarks/mel_refiner_probe.py's RUN/last.pt")
    ap.add_argument("--steps", type=int, default=4, help="uniform Euler steps at synthesis")
    ap.add_argument("--times", default=None,
                    help="the Euler steps' flow times instead, comma-separated (0.1,0.3: bdl's)")
    ap.add_argument("--half", action="store_true",
                    help="store every float weight (the TTS's and the refiner's) as float16")
    ap.add_argument("--out", type=Path, default=None, help="default: rewrite --tts in place (atomically)")
    a = ap.parse_args(argv)
    if a.steps < 1:
        print(f"error: --steps must be >= 1, got {a.steps}", file=sys.stderr)
        return 2
    try:
        times = parse_times(a.times) if a.times else None
    except ValueError as e:
        print(f"error: --times {a.times!r}: {e}", file=sys.stderr)
        return 2
    cmd = "recipes/demo/attach_refiner.py " + " ".join(shlex.quote(x) for x in (argv or sys.argv[1:]))
    attach(a.tts, a.checkpoint, a.out or a.tts, a.steps, a.half, cmd, times)
    print(f"wrote {a.out or a.tts} (the TTS's tensors unchanged, the refiner's under {PREFIX})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
