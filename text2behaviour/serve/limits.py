"""Server limits: request validation, body size, the job queue, JSON errors.

Every refusal is an HTTPError whose response is `{"error": "...", "status": N}` (and `"field"`
when one request field is at fault), so a client can show it as one line.
"""

from __future__ import annotations

import asyncio
import contextlib
import math
from dataclasses import dataclass, field
from typing import Any

from text2behaviour.core.errors import InputError
from text2behaviour.pipeline.options import MAX_TEMPERATURE, MODES, STYLE_UNITS, SynthesisOptions

__all__ = ["MIN_TOKEN_CHARS", "ServeConfig", "HTTPError", "JobQueue", "Slot", "parse_request", "parse_style"]

MIN_TOKEN_CHARS = 16


@dataclass
class ServeConfig:
    max_chars: int = 2000  # text length (characters) per request
    max_body_bytes: int = 64_000  # request body / WebSocket message size
    workers: int = 1  # jobs that run at once (synthesis and streams share them)
    max_queue: int = 4  # jobs that may wait for a worker; more get 429
    job_timeout_s: float = 120.0  # a synthesis or stream taking longer is refused with 504
    stream_lead_s: float | None = 2.0  # streamed motion runs at most this far ahead of playback
    keep_results: int = 50  # finished results kept for download (oldest removed first)
    max_temperature: float = MAX_TEMPERATURE  # the CLI's limit: one set of limits
    warmup: bool = True  # one short synthesis at start-up, so the first request is not slow
    allow_hosts: tuple[str, ...] = ()  # Host names served besides localhost, 127.0.0.1, [::1] (serve/access.py)
    token: str | None = field(default=None, repr=False)  # access token /api and the WebSocket need (401)

    def __post_init__(self) -> None:
        for flag, v, lo in (("--max-chars", self.max_chars, 1), ("max_body_bytes", self.max_body_bytes, 100),
                            ("--workers", self.workers, 1), ("--queue", self.max_queue, 0),
                            ("--timeout", self.job_timeout_s, 1e-3), ("keep_results", self.keep_results, 1)):
            if not isinstance(v, (int, float)) or isinstance(v, bool) or not v >= lo:
                raise InputError(f"{flag} must be >= {lo:g}, got {v!r}")
        if self.stream_lead_s is not None and not self.stream_lead_s > 0:
            raise InputError(f"--lead must be > 0 (or None), got {self.stream_lead_s!r}")
        self.allow_hosts = tuple(self.allow_hosts)
        for h in self.allow_hosts:
            if not isinstance(h, str) or not h.strip() or any(c.isspace() or c in "/@?#" for c in h.strip()):
                raise InputError(f"--allow-host must be a host name or address, got {h!r}")
        if self.token is not None:  # never echoed: the message names the rule, not the value
            if not isinstance(self.token, str) or len(self.token) < MIN_TOKEN_CHARS or not all(
                    "!" <= c <= "~" for c in self.token):
                raise InputError(f"--token (T2B_TOKEN) must be at least {MIN_TOKEN_CHARS} printable ASCII characters "
                                 "without spaces, e.g. python -c 'import secrets; print(secrets.token_urlsafe())'")

    def public(self) -> dict[str, Any]:
        return {"max_chars": self.max_chars, "max_body_bytes": self.max_body_bytes, "workers": self.workers,
                "max_queue": self.max_queue, "job_timeout_s": self.job_timeout_s,
                "stream_lead_s": self.stream_lead_s, "max_temperature": self.max_temperature,
                "default_temperature": SynthesisOptions.temperature}


class HTTPError(Exception):
    def __init__(self, status: int, message: str, field: str | None = None) -> None:
        super().__init__(message)
        self.status, self.message, self.field = status, message, field

    def body(self) -> dict[str, Any]:
        d: dict[str, Any] = {"error": self.message, "status": self.status}
        if self.field:
            d["field"] = self.field
        return d


_FIELDS = {"text", "style", "style_units", "temperature", "seed", "pace", "breaths", "fillers"}


def _number(d: dict, name: str, default: float, lo: float, hi: float) -> float:
    v = d.get(name, default)
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or not lo <= v <= hi:
        raise HTTPError(422, f"{name} must be a number from {lo:g} to {hi:g}, got {v!r}", name)
    return float(v)


def parse_request(d: Any, cfg: ServeConfig, style_names: list[str]) -> dict[str, Any]:
    """A synthesis request (POST body or stream start) -> keyword arguments; HTTPError 422 naming
    the field otherwise. Unknown fields are refused, so a typo is never silently ignored."""
    if not isinstance(d, dict):
        raise HTTPError(422, "the request must be a JSON object")
    unknown = sorted(set(d) - _FIELDS - {"type"})
    if unknown:
        raise HTTPError(422, f"unknown field {unknown[0]!r}; allowed: {', '.join(sorted(_FIELDS))}", unknown[0])
    text = d.get("text")
    if not isinstance(text, str) or not text.strip():
        raise HTTPError(422, "text must be a non-empty string", "text")
    if len(text) > cfg.max_chars:
        raise HTTPError(413, f"text has {len(text)} characters; this server takes at most {cfg.max_chars}", "text")
    seed = d.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed < 2**31:
        raise HTTPError(422, f"seed must be an integer from 0 to 2^31 - 1, got {seed!r}", "seed")
    out = {"text": text, "seed": seed, "style": parse_style(d.get("style"), style_names),
           "temperature": _number(d, "temperature", SynthesisOptions.temperature, 0.0, cfg.max_temperature),
           "pace": _number(d, "pace", 1.0, 0.25, 4.0)}
    for name, ok in (("breaths", MODES), ("fillers", MODES), ("style_units", STYLE_UNITS)):
        v = d.get(name, ok[0])
        if v not in ok:
            raise HTTPError(422, f"{name} must be one of {', '.join(ok)}, got {v!r}", name)
        out[name] = v
    return out


def parse_style(style: Any, names: list[str]) -> dict[str, float]:
    if style is None:
        return {}
    if not isinstance(style, dict):
        raise HTTPError(422, "style must be an object such as {\"height\": 0.8}", "style")
    out = {}
    for k, v in style.items():
        if k not in names:
            raise HTTPError(422, f"unknown style {k!r}; this model knows: {', '.join(names) or '(none)'}", "style")
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise HTTPError(422, f"style {k!r} must be a number, got {v!r}", "style")
        out[k] = float(v)
    return out


class Slot:
    """A worker slot; released once, at the end of the `async with` or, when deferred, when the
    job's thread ends."""

    def __init__(self, queue: JobQueue) -> None:
        self.queue, self.released, self.deferred = queue, False, False

    def release(self) -> None:
        if not self.released:
            self.released = True
            self.queue.running -= 1
            self.queue._sem.release()

    async def run(self, fn, timeout: float | None):
        """Run fn() in a thread; on timeout answer 504 and keep the slot until the thread ends."""
        loop = asyncio.get_running_loop()
        fut = loop.run_in_executor(None, fn)
        try:
            return await asyncio.wait_for(asyncio.shield(fut), timeout)
        except (TimeoutError, asyncio.CancelledError) as e:
            self.deferred = True
            fut.add_done_callback(lambda _f: loop.call_soon_threadsafe(self.release))
            if isinstance(e, asyncio.CancelledError):  # the client went away
                raise
            raise HTTPError(504, f"synthesis took longer than {timeout:g} s; try a shorter text") from None


class JobQueue:
    """At most `workers` jobs at once and `max_queue` waiting (more: 429). A slot is held until
    its thread ends, even after a 504 answer: a thread cannot be stopped."""

    def __init__(self, workers: int, max_queue: int) -> None:
        self.workers, self.max_queue = max(1, workers), max(0, max_queue)
        self.running = 0
        self.waiting = 0
        self._sem: asyncio.Semaphore | None = None

    @contextlib.asynccontextmanager
    async def slot(self):
        if self._sem is None:
            self._sem = asyncio.Semaphore(self.workers)
        if self.running >= self.workers and self.waiting >= self.max_queue:
            raise HTTPError(429, f"server busy: {self.running} job(s) running and {self.waiting} waiting; "
                                 "try again later")
        self.waiting += 1
        try:
            await self._sem.acquire()
        finally:
            self.waiting -= 1
        self.running += 1
        slot = Slot(self)
        try:
            yield slot
        finally:
            if not slot.deferred:
                slot.release()
