"""Offline teacher synthesisers (system packages from Debian), called as subprocesses.

Each teacher turns a list of plain-text phrases into float32 mono waveforms.
Nothing is downloaded: the voices come with the apt packages named in APT.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import tempfile
from dataclasses import dataclass

import numpy as np
import soundfile as sf

# teacher name -> (command line builder kind, voice, apt packages)
TEACHERS: dict[str, tuple[str, str, tuple[str, ...]]] = {
    "flite-slt": ("flite", "slt", ("flite",)),
    "flite-kal16": ("flite", "kal16", ("flite",)),
    "flite-awb": ("flite", "awb", ("flite",)),
    "flite-rms": ("flite", "rms", ("flite",)),
    "festival-slt-hts": ("festival", "voice_cmu_us_slt_arctic_hts", ("festival", "festvox-us-slt-hts")),
    "festival-kal": ("festival", "voice_kal_diphone", ("festival", "festvox-kallpc16k")),
    "espeak-ng": ("espeak", "en-us", ("espeak-ng",)),
}
DEFAULT_TEACHER = "flite-rms"  # chosen by measured WER and stability: see README.md


def apt_command(name: str) -> str:
    return "apt-get update && apt-get install -y " + " ".join(TEACHERS[name][2])


def missing(name: str) -> str | None:
    """None when the teacher is installed, else a one-line message with the apt command."""
    kind, voice, _ = TEACHERS[name]
    exe = {"flite": "flite", "festival": "text2wave", "espeak": "espeak-ng"}[kind]
    if shutil.which(exe) is None:
        return f"teacher {name!r} needs {exe}: run `{apt_command(name)}`"
    if kind == "festival":
        sub = {"voice_cmu_us_slt_arctic_hts": "us/cmu_us_slt_arctic_hts",
               "voice_kal_diphone": "english/kal_diphone"}[voice]
        if not os.path.isdir(f"/usr/share/festival/voices/{sub}"):
            return f"teacher {name!r} needs its voice: run `{apt_command(name)}`"
    return None


@dataclass
class Teacher:
    """Synthesise phrases with one installed teacher voice.

    `stretch` > 1 slows speech (festival Duration_Stretch / flite duration_stretch).
    """

    name: str = DEFAULT_TEACHER

    def synth(self, phrases: list[str], stretch: list[float] | None = None) -> list[tuple[np.ndarray, int]]:
        """Return one (float32 mono waveform, sample rate) per phrase, in order."""
        kind, voice, _ = TEACHERS[self.name]
        stretch = stretch or [1.0] * len(phrases)
        with tempfile.TemporaryDirectory(prefix="t2b_teacher_") as tmp:
            paths = [os.path.join(tmp, f"{i}.wav") for i in range(len(phrases))]
            if kind == "festival":
                self._festival(voice, phrases, stretch, paths, tmp)
            else:
                for text, s, p in zip(phrases, stretch, paths, strict=True):
                    if kind == "flite":
                        cmd = ["flite", "-voice", voice, "--setf", f"duration_stretch={s:.3f}", "-t", text, "-o", p]
                    else:
                        cmd = ["espeak-ng", "-v", voice, "-s", str(int(170 / s)), "-w", p, text]
                    subprocess.run(cmd, check=True, capture_output=True, timeout=120)
            out = []
            for p in paths:
                wav, sr = sf.read(p, dtype="float32", always_2d=True)
                out.append((wav.mean(axis=1), sr))
        return out

    @staticmethod
    def _festival(voice: str, phrases: list[str], stretch: list[float], paths: list[str], tmp: str) -> None:
        # One festival process per batch: its start-up (~0.3 s) dwarfs a short phrase.
        lines = [f"({voice})"]
        for text, s, p in zip(phrases, stretch, paths, strict=True):
            esc = text.replace("\\", " ").replace('"', " ")
            lines.append(f"(Parameter.set 'Duration_Stretch {s:.3f})")
            lines.append(f'(utt.save.wave (SynthText "{esc}") "{p}" \'riff)')
        script = os.path.join(tmp, "batch.scm")
        with open(script, "w") as f:
            f.write("\n".join(lines) + "\n")
        subprocess.run(["festival", "--batch", script], check=True, capture_output=True, timeout=600)
