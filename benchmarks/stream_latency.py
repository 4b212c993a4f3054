"""Latency to the first audio and motion chunk of a streamed ~10 s utterance, through the real
server (uvicorn + WebSocket client), against the whole-file POST /api/synthesize, interleaved.

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/stream_latency.py [--reps 7] [--threads 1]

Shipped default models, Griffin-Lim vocoder, the server's defaults except stream_lead_s=None
(motion as fast as possible, so "done" is the compute time, not the playback time).

It prints the first-chunk latency (the later of the first audio and the first motion message,
at the client; median of the repetitions) against the 0.5 s target, and its split by stage from
the stream's own clock (the "timings" of the done message): the TTS of the first chunk, the
vocoder's first block, the first motion block (MoGlow frames, smoothing look-ahead, BVH rows),
and the server + WebSocket hand-off. first_motion_cpu is the CPU time the stream's thread spent
until its first motion block: on a loaded machine, about what a quiet one takes.
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import statistics
import threading
import time
import urllib.request

TEXT = ("So, uh, I was thinking about this the other day. [breath] And, um, it really is quite "
        "simple, you know. We take the words and turn them into speech.")
TARGET_S = 0.5


def start_server(threads: int):
    import torch
    import uvicorn

    from text2behaviour.pipeline.synthesizer import Synthesizer
    from text2behaviour.serve.app import create_app
    from text2behaviour.serve.limits import ServeConfig

    torch.set_num_threads(threads)
    app = create_app(Synthesizer.load(), ServeConfig(stream_lead_s=None, warmup=True))
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    srv = uvicorn.Server(uvicorn.Config(app, host="127.0.0.1", port=port, log_level="warning"))
    threading.Thread(target=srv.run, daemon=True).start()
    while not srv.started:
        time.sleep(0.05)
    return port


def stream_once(port: int) -> dict:
    from websockets.sync.client import connect

    t0 = time.perf_counter()
    first = {}
    with connect(f"ws://127.0.0.1:{port}/api/stream", max_size=None) as ws:
        ws.send(json.dumps({"type": "start", "text": TEXT, "seed": 0, "temperature": 0.8}))
        while True:
            m = ws.recv()
            if isinstance(m, bytes):
                continue
            m = json.loads(m)
            if m["type"] in ("audio", "motion") and m["type"] not in first:
                first[m["type"]] = time.perf_counter() - t0
            if m["type"] == "done":
                return {"first_chunk_s": max(first.values()), "first_audio_s": first["audio"],
                        "first_motion_s": first["motion"], "done_s": time.perf_counter() - t0,
                        "duration_s": m["duration_s"], "timings": m["timings"]}
            if m["type"] == "error":
                raise SystemExit(m["error"])


def post_once(port: int) -> float:
    t0 = time.perf_counter()
    req = urllib.request.Request(f"http://127.0.0.1:{port}/api/synthesize", method="POST",
                                 data=json.dumps({"text": TEXT, "seed": 0, "temperature": 0.8}).encode(),
                                 headers={"content-type": "application/json"})
    with urllib.request.urlopen(req, timeout=300) as r:
        json.load(r)
    return time.perf_counter() - t0


def split(r: dict) -> dict:
    """Seconds spent in each stage before the first motion chunk reached the client."""
    t = r["timings"]
    return {"tts_first_chunk": t["tts"], "vocoder_first_block": t["vocoder"] - t["tts"],
            "motion_first_block": t["first_motion"] - t["vocoder"],
            "server_and_transport": r["first_motion_s"] - t["first_motion"]}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--reps", type=int, default=7)
    ap.add_argument("--threads", type=int, default=1)
    a = ap.parse_args()
    port = start_server(a.threads)
    runs, posts = [], []
    for _ in range(a.reps):  # interleaved: the machine is shared, load drifts
        runs.append(stream_once(port))
        posts.append(post_once(port))
    med = lambda xs: round(statistics.median(xs), 3)  # noqa: E731
    first = med(r["first_chunk_s"] for r in runs)
    print(json.dumps({
        "text_chars": len(TEXT), "speech_s": round(runs[0]["duration_s"], 2), "reps": a.reps,
        "torch_threads": a.threads, "cpus": os.cpu_count(), "loadavg": [round(x, 1) for x in os.getloadavg()],
        "first_chunk_median_s": first, "target_s": TARGET_S, "meets_target": first <= TARGET_S,
        "first_chunk_runs_s": [round(r["first_chunk_s"], 3) for r in runs],
        "first_audio_median_s": med(r["first_audio_s"] for r in runs),
        "first_motion_median_s": med(r["first_motion_s"] for r in runs),
        "first_chunk_split_median_s": {k: med(split(r)[k] for r in runs) for k in split(runs[0])},
        "first_motion_cpu_median_s": med(r["timings"]["first_motion_cpu"] for r in runs),
        "stream_done_median_s": med(r["done_s"] for r in runs),
        "post_whole_file_median_s": med(posts),
        "ratio_first_chunk_to_whole_file": round(first / statistics.median(posts), 3)}, indent=2))
    verdict = "meets" if first <= TARGET_S else "misses"
    print(f"first audio+motion chunk: {first:.3f} s (median of {a.reps}), {verdict} the {TARGET_S} s target "
          f"at load {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs")


if __name__ == "__main__":
    main()
