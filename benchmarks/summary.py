"""`make bench`: run the performance benchmarks one after another and print one Markdown table
of their results (each benchmark prints its own ratios, measured in its own run, and a SUMMARY
line this script collects).

    .venv/bin/python benchmarks/summary.py [--only render_speed,cold_start] [--piper PATH] [--models DIR]
                                           [--baseline OTHER/t2b]

--baseline goes to cold_start and tts_vs_piper (another installation timed in the same runs).
"""

from __future__ import annotations

import argparse
import json
import re
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).parent
BENCHMARKS = ["render_speed", "preview_prestart", "cold_start", "rtf_flops", "tts_vs_piper", "long_text", "batch_jobs"]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--only", default=None, help="comma-separated benchmark names")
    ap.add_argument("--piper", default=None)
    ap.add_argument("--models", default=None)
    ap.add_argument("--baseline", default=None)
    a = ap.parse_args()
    names = a.only.split(",") if a.only else BENCHMARKS
    table, machines = [], []
    for name in names:
        cmd = [sys.executable, str(HERE / f"{name}.py")] + (["--models", a.models] if a.models else [])
        cmd += ["--piper", a.piper] if a.piper and name == "tts_vs_piper" else []
        cmd += ["--baseline", a.baseline] if a.baseline and name in ("cold_start", "tts_vs_piper") else []
        print(f"== {name}", flush=True)
        r = subprocess.run(cmd, capture_output=True, text=True)
        for line in r.stdout.splitlines():
            if line.startswith("SUMMARY "):
                s = json.loads(line[len("SUMMARY "):])
                machines.append(s["machine"])
                table += [(name, row) for row in s["rows"]]
            else:
                print("   " + line)
        if r.returncode != 0:
            print(f"   FAILED ({r.returncode}): {r.stderr.strip()[-500:]}")
            table.append((name, {"name": "(failed)", "value": None, "unit": "", "target": "", "met": None,
                                 "note": r.stderr.strip().splitlines()[-1][:80] if r.stderr.strip() else ""}))
    print("\nmachine: " + (machines[0] if machines else "?") + "; 1 thread per process unless stated")
    print("\n| benchmark | measure | value | target | value / target | met | note |\n|---|---|---|---|---|---|---|")
    for name, row in table:
        met = {True: "met", False: "not met", None: ""}[row["met"]]
        value = "-" if row["value"] is None else f"{row['value']} {row['unit']}".strip()
        ratio = ratio_to_target(row)
        print(f"| {name} | {row['name']} | {value} | {row['target']} | {ratio} | {met} | {row['note']} |")


def ratio_to_target(row: dict) -> str:
    """value / limit for a numeric `<= limit` target (below 1: met with that margin), else ''."""
    m = re.fullmatch(r"\s*<=\s*([0-9.]+)\b.*", str(row.get("target") or ""))
    if not m or row.get("value") is None or float(m.group(1)) == 0:
        return ""
    return f"{float(row['value']) / float(m.group(1)):.2f}"


if __name__ == "__main__":
    main()
