"""`t2b serve`: the HTTP + WebSocket server and the browser viewer (text2behaviour/serve/)."""

from __future__ import annotations

from pathlib import Path
from typing import List, Optional

import typer

from text2behaviour.cli import params
from text2behaviour.cli.app import app, log


@app.command("serve")
def serve_cmd(
    host: str = typer.Option(
        "127.0.0.1", "--host", help="Address to bind (0.0.0.0: every interface; any but loopback needs --token)."),
    port: int = typer.Option(8000, "--port"),
    models: params.Models = None,
    vocoder: params.Vocoder = "griffinlim",
    threads: int = typer.Option(1, "--threads", help="CPU threads."),
    max_chars: int = typer.Option(2000, "--max-chars", help="Longest text a request may send."),
    workers: int = typer.Option(1, "--workers", help="Jobs (synthesis or streams) running at once."),
    queue: int = typer.Option(4, "--queue", help="Jobs that may wait for a worker; more get 429."),
    timeout: float = typer.Option(120.0, "--timeout", help="Seconds a job may take; then 504."),
    lead: float = typer.Option(
        2.0, "--lead", help="Streamed motion runs at most this many seconds ahead of playback (0: no limit)."),
    results: Optional[Path] = typer.Option(
        None, "--results", help="Folder for results (default: a temporary one); the server removes only the "
                                "result folders it wrote there."),
    results_mb: float = typer.Option(500.0, "--results-mb", help="Megabytes the kept results may take (oldest "
                                                                  "removed first; a larger result gets 413)."),
    read_timeout: float = typer.Option(
        10.0, "--read-timeout", help="Seconds a request's head, its body or a stream's start message may take."),
    client_jobs: Optional[int] = typer.Option(
        None, "--client-jobs", show_default=False,
        help="Jobs one client address may have running or waiting (default: half of --workers + --queue)."),
    allow_host: Optional[List[str]] = typer.Option(
        None, "--allow-host", help="Host name the server answers for, besides localhost and the bound address "
                                   "(repeatable; other Host headers get 421)."),
    token: Optional[str] = typer.Option(
        None, "--token", envvar="T2B_TOKEN", show_envvar=True, show_default=False,
        help="Access token every /api request must bring (Authorization: Bearer TOKEN or ?token=); "
             "required off loopback."),
) -> None:
    """HTTP + WebSocket API and the browser viewer at http://HOST:PORT/ (docs/USER_GUIDE.md)."""
    from text2behaviour.serve.limits import ServeConfig
    from text2behaviour.serve.run import serve

    opts = params.synthesis_options(vocoder=vocoder)  # checks --vocoder
    cfg = ServeConfig(max_chars=max_chars, workers=workers, max_queue=queue, job_timeout_s=timeout,
                      stream_lead_s=lead if lead > 0 else None, allow_hosts=tuple(allow_host or ()),
                      results_mb=results_mb, read_timeout_s=read_timeout, max_client_jobs=client_jobs,
                      token=token or None)  # T2B_TOKEN="" is no token
    serve(models, opts.vocoder, host, port, cfg, results, threads, log=log)
