"""Latency to the first audio and motion chunk of a streamed ~10 s utterance, through the real
server (uvicorn + WebSocket client), against the whole-file POST /api/synthesize, interleaved.

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/stream_latency.py [--reps 5] [--threads 1]

Shipped default models, Griffin-Lim vocoder, the server's defaults except stream_lead_s=None
(motion as fast as possible, so "done" is the compute time, not the playback time).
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
                return {"first_audio_s": first["audio"], "first_motion_s": first["motion"],
                        "done_s": time.perf_counter() - t0, "duration_s": m["duration_s"]}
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


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--reps", type=int, default=5)
    ap.add_argument("--threads", type=int, default=1)
    a = ap.parse_args()
    port = start_server(a.threads)
    runs, posts = [], []
    for _ in range(a.reps):  # interleaved: the machine is shared, load drifts
        runs.append(stream_once(port))
        posts.append(post_once(port))
    med = {k: round(statistics.median(r[k] for r in runs), 3) for k in runs[0]}
    print(json.dumps({"text_chars": len(TEXT), "reps": a.reps, "torch_threads": a.threads,
                      "cpus": os.cpu_count(), "loadavg": os.getloadavg(), "stream_median": med,
                      "stream_first_chunk_max_s": [round(max(r["first_audio_s"], r["first_motion_s"]), 3)
                                                   for r in runs],
                      "post_whole_file_median_s": round(statistics.median(posts), 3),
                      "ratio_first_chunk_to_whole_file": round(max(med["first_audio_s"], med["first_motion_s"])
                                                               / statistics.median(posts), 3)}, indent=2))


if __name__ == "__main__":
    main()
