"""Run the server with uvicorn: models loaded once, then serve until interrupted."""

from __future__ import annotations

import dataclasses
import errno
import os
import socket
from pathlib import Path

from text2behaviour.core.errors import DependencyError, InputError, OutputError
from text2behaviour.serve.limits import ServeConfig

__all__ = ["serve", "bind"]


def bind(host: str, port: int) -> socket.socket:
    """A TCP socket bound to host:port (not yet listening); InputError for a host this machine
    cannot bind, OutputError (exit 6) for a port in use."""
    addr = host.strip().strip("[]")
    family = socket.AF_INET6 if ":" in addr else socket.AF_INET
    sock = socket.socket(family, socket.SOCK_STREAM)
    try:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        sock.bind((addr, port))
    except OSError as e:
        sock.close()
        if e.errno == errno.EADDRINUSE:
            raise OutputError(f"port {port} on {host} is in use (another server?); pick another with --port") from None
        if e.errno == errno.EACCES:
            raise InputError(f"--port {port}: permission denied (ports below 1024 need privileges)") from None
        raise InputError(f"--host {host!r} is not an address of this machine ({e.strerror or e})") from None
    except OverflowError:  # pragma: no cover - the port is checked before
        sock.close()
        raise InputError(f"--port must be 1-65535, got {port}") from None
    return sock


def serve(models: str | os.PathLike | None = None, vocoder: str = "griffinlim", host: str = "127.0.0.1",
          port: int = 8000, config: ServeConfig | None = None, results: str | os.PathLike | None = None,
          threads: int = 1, log=None) -> None:
    """Load the models and serve the API and viewer on host:port (blocks).

    The socket is bound first, so a bad --host or a port in use fails before the models load.
    Bound to an address other than loopback, the server needs `config.token` (InputError
    otherwise); it answers for the bound address besides `config.allow_hosts`.

    threads: CPU threads (pipeline.threads.use_threads; torch's too, if a stage loads it). Requests
    run one stage after another and each stage is small, so more threads gain little and, on a
    shared machine, cost a lot (docs/USER_GUIDE.md)."""
    from text2behaviour.serve.access import is_loopback

    config = config or ServeConfig()
    if not 0 < port < 65536:
        raise InputError(f"--port must be 1-65535, got {port}")
    if threads < 1:
        raise InputError(f"--threads must be >= 1, got {threads}")
    if not host.strip():
        raise InputError("--host must be an address or a name, got ''")
    if results is not None and Path(results).exists() and not Path(results).is_dir():
        raise InputError(f"--results {results} is a file; give a folder")
    try:
        import uvicorn
    except ImportError:
        raise DependencyError("t2b serve needs the serve extra: pip install 'text2behaviour[serve]'") from None
    from text2behaviour.pipeline.synthesizer import Synthesizer
    from text2behaviour.pipeline.threads import use_threads
    from text2behaviour.serve.app import create_app

    sock = bind(host, port)  # not listening until the models are loaded
    try:
        if not is_loopback(host) and config.token is None:
            raise InputError(f"--host {host} is reachable from other machines: give an access token with --token "
                             "or T2B_TOKEN (or bind 127.0.0.1)")
        config = dataclasses.replace(config, allow_hosts=(*config.allow_hosts, host.strip()))
        use_threads(threads)
        synth = Synthesizer.load(models, vocoder=vocoder)
        app = create_app(synth, config, Path(results) if results is not None else None, vocoder)
        if log:
            shown = f"[{host}]" if ":" in host and not host.startswith("[") else host
            log(f"t2b serve: http://{shown}:{port}/ (API under /api{'; token required' if config.token else ''}; "
                "Ctrl-C stops)")
        # no access log: it would print query strings, and the viewer's carry ?token=
        server = uvicorn.Server(uvicorn.Config(app, log_level="warning", access_log=False, ws="auto"))
        server.run(sockets=[sock])
    finally:
        sock.close()
