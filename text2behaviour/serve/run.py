"""Run the server with uvicorn: models loaded once, then serve until interrupted."""

from __future__ import annotations

import os
from pathlib import Path

from text2behaviour.core.errors import DependencyError, InputError
from text2behaviour.serve.limits import ServeConfig

__all__ = ["serve"]


def serve(models: str | os.PathLike | None = None, vocoder: str = "griffinlim", host: str = "127.0.0.1",
          port: int = 8000, config: ServeConfig | None = None, results: str | os.PathLike | None = None,
          threads: int = 1, log=None) -> None:
    """Load the models and serve the API and viewer on host:port (blocks).

    threads: CPU threads (pipeline.threads.use_threads; torch's too, if a stage loads it). Requests
    run one stage after another and each stage is small, so more threads gain little and, on a
    shared machine, cost a lot (docs/USER_GUIDE.md)."""
    try:
        import uvicorn
    except ImportError:
        raise DependencyError("t2b serve needs the serve extra: pip install 'text2behaviour[serve]'") from None
    from text2behaviour.pipeline.synthesizer import Synthesizer
    from text2behaviour.pipeline.threads import use_threads
    from text2behaviour.serve.app import create_app

    if not 0 < port < 65536:
        raise InputError(f"--port must be 1-65535, got {port}")
    if threads < 1:
        raise InputError(f"--threads must be >= 1, got {threads}")
    use_threads(threads)
    synth = Synthesizer.load(models, vocoder=vocoder)
    app = create_app(synth, config, Path(results) if results is not None else None, vocoder)
    if log:
        log(f"t2b serve: http://{host}:{port}/ (API under /api; Ctrl-C stops)")
    uvicorn.run(app, host=host, port=port, log_level="warning", ws="auto")
