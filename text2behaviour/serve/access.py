"""Who may talk to the server: the Host allow-list, the Origin check and the access token.

An ASGI middleware in front of every HTTP request and WebSocket handshake, checked in this order:

- Host (DNS rebinding): the request's Host name (its port aside) must be an allowed host:
  localhost, 127.0.0.1, [::1], ::1, the bound address and `--allow-host` names; else 421.
- Origin (cross-site requests, WebSocket hijacking): when a request carries an Origin header,
  its host must be an allowed host; else 403. No Origin (curl, scripts) passes.
- Token: when the server has one, every /api request and the WebSocket must bring it, as
  `Authorization: Bearer TOKEN` or a `token` query parameter (what the viewer and the
  WebSocket can send); else 401. The viewer page and its static files need none.

A WebSocket handshake refused is answered with that status and the JSON error (no 101).
The token is compared with hmac.compare_digest and is never part of an answer.
"""

from __future__ import annotations

import hmac
import ipaddress
from urllib.parse import parse_qsl, urlsplit

from starlette.datastructures import Headers
from starlette.responses import JSONResponse

__all__ = ["LOCAL_HOSTS", "AccessGuard", "host_name", "host_forms", "is_loopback"]

LOCAL_HOSTS = ("localhost", "127.0.0.1", "[::1]", "::1")


_HOST_CHARS = frozenset("abcdefghijklmnopqrstuvwxyz0123456789.-:[]_")


def host_name(host: str) -> str:
    """A Host header (or a URL's netloc) without its port, lower case: "[::1]:8000" -> "[::1]",
    "Example.org.:80" -> "example.org"; a bare IPv6 address is kept whole. A header with any
    other character ("127.0.0.1:80@evil.example", user info, a path) gives "", which no
    allow-list holds."""
    h = host.strip().lower()
    if not set(h) <= _HOST_CHARS:
        return ""
    if h.startswith("["):
        end = h.find("]")
        return h[: end + 1] if end > 0 else h
    if h.count(":") == 1:
        h = h.split(":", 1)[0]
    return h.rstrip(".")


def host_forms(host: str) -> set[str]:
    """The names a Host header may use for `host`: an IPv6 address bare and in brackets."""
    h = host_name(host)
    bare = h.strip("[]")
    try:
        if ipaddress.ip_address(bare).version == 6:
            return {bare, f"[{bare}]"}
    except ValueError:
        pass
    return {h}


def is_loopback(host: str) -> bool:
    """Whether an address (or "localhost") reaches this machine only."""
    h = host.strip().strip("[]").lower().rstrip(".")
    if h == "localhost":
        return True
    try:
        return ipaddress.ip_address(h).is_loopback
    except ValueError:
        return False


def _origin_host(origin: str) -> str:
    try:
        return host_name(urlsplit(origin.strip()).netloc)
    except ValueError:  # not a URL ("http://[::1")
        return ""


class AccessGuard:
    """ASGI middleware: Host, Origin and token checks (module docstring)."""

    def __init__(self, app, hosts, token: str | None = None) -> None:
        self.app, self.token = app, token
        self.hosts: set[str] = set()
        for h in (*LOCAL_HOSTS, *hosts):
            self.hosts |= host_forms(h)

    async def __call__(self, scope, receive, send) -> None:
        if scope["type"] not in ("http", "websocket"):
            return await self.app(scope, receive, send)
        refusal = self.check(scope)
        if refusal is None:
            return await self.app(scope, receive, send)
        status, message = refusal
        headers = {"www-authenticate": "Bearer"} if status == 401 else None
        response = JSONResponse({"error": message, "status": status}, status_code=status, headers=headers)
        if scope["type"] == "websocket" and "websocket.http.response" not in scope.get("extensions", {}):
            await send({"type": "websocket.close", "code": 1008})  # the server answers 403
            return
        await response(scope, receive, send)

    def check(self, scope) -> tuple[int, str] | None:
        headers = Headers(scope=scope)
        host = headers.get("host")
        if host is None or host_name(host) not in self.hosts:
            shown = "none" if host is None else repr(host_name(host)[:100])
            return 421, (f"this server does not answer for Host {shown}; start t2b serve with "
                         "--allow-host NAME to serve that name")
        origin = headers.get("origin")
        if origin is not None and _origin_host(origin) not in self.hosts:
            return 403, f"cross-origin request from {origin[:100]!r} refused"
        if self.token is not None and scope["path"].startswith("/api") and not self._has_token(scope, headers):
            return 401, "this server needs its access token (Authorization: Bearer TOKEN, or ?token=TOKEN)"
        return None

    def _has_token(self, scope, headers: Headers) -> bool:
        want = self.token.encode()
        auth = headers.get("authorization", "")
        scheme, _, given = auth.partition(" ")
        if scheme.lower() == "bearer" and hmac.compare_digest(given.strip().encode(), want):
            return True
        query = scope.get("query_string", b"").decode("latin-1")
        return any(k == "token" and hmac.compare_digest(v.encode(), want) for k, v in parse_qsl(query))
