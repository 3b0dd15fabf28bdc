"""What a hostile page or client may not do over HTTP and WebSocket (added by ``create_app``):

* :class:`TrustedHostMiddleware` (Starlette's): a ``Host`` header outside ``Settings.allowed_hosts``
  answers 400, for requests and WebSocket handshakes alike (DNS rebinding reads nothing);
* :class:`OriginCheck`: a state-changing request (POST/PUT/PATCH/DELETE) or a WebSocket handshake
  whose ``Origin`` is neither the server's own origin nor in ``Settings.allowed_origins`` answers
  403 (a WebSocket is refused before it is accepted);
* :class:`SecurityHeaders`: a Content-Security-Policy that lets a page run only the server's own
  scripts, nosniff, no referrer, no framing, on every HTTP answer.
"""

from __future__ import annotations

import json
from collections.abc import Iterable

from starlette.datastructures import Headers
from starlette.middleware.trustedhost import TrustedHostMiddleware
from starlette.types import ASGIApp, Message, Receive, Scope, Send

__all__ = ["CONTENT_SECURITY_POLICY", "OriginCheck", "SecurityHeaders", "TrustedHostMiddleware",
           "normalize_origin"]

STATE_CHANGING = frozenset({"POST", "PUT", "PATCH", "DELETE"})
# Plotly sets style attributes and writes <style> rules at run time: styles may be inline, scripts
# may not. Plot images (the modebar's "download as png") are data: URLs.
CONTENT_SECURITY_POLICY = ("default-src 'self'; script-src 'self'; style-src 'self' 'unsafe-inline'; "
                           "img-src 'self' data: blob:; connect-src 'self'; object-src 'none'; "
                           "frame-ancestors 'none'; base-uri 'none'; form-action 'self'")
SECURITY_HEADERS = (
    (b"content-security-policy", CONTENT_SECURITY_POLICY.encode()),
    (b"x-content-type-options", b"nosniff"),
    (b"referrer-policy", b"no-referrer"),
    (b"x-frame-options", b"DENY"),
)
_DEFAULT_PORTS = {"http": "80", "https": "443"}
_HTTP_SCHEME = {"ws": "http", "wss": "https", "http": "http", "https": "https"}


def normalize_origin(origin: str) -> str:
    """``scheme://host[:port]`` lower-cased, without a default port (as browsers send ``Origin``)."""
    origin = origin.strip().rstrip("/").lower()
    scheme, sep, netloc = origin.partition("://")
    if not sep:
        return origin
    scheme = _HTTP_SCHEME.get(scheme, scheme)
    host, colon, port = netloc.rpartition(":")
    if colon and port.isdigit() and "]" not in port and port == _DEFAULT_PORTS.get(scheme):
        netloc = host
    return f"{scheme}://{netloc}"


def own_origin(scope: Scope, headers: Headers) -> str:
    """The origin the request was made to: its scheme and its (already allowed) Host header."""
    return normalize_origin(f"{scope.get('scheme', 'http')}://{headers.get('host', '')}")


class OriginCheck:
    """Refuse cross-site state changes and WebSocket handshakes (pure ASGI: http and websocket)."""

    def __init__(self, app: ASGIApp, allowed_origins: Iterable[str] = ()):
        self.app = app
        self.allowed = {normalize_origin(o) for o in allowed_origins}

    def _foreign(self, scope: Scope) -> str | None:
        headers = Headers(scope=scope)
        origin = headers.get("origin")
        if origin is None:
            return None  # not sent by a browser page (curl, the sensor gateway, same-origin GET)
        norm = normalize_origin(origin)
        if norm == own_origin(scope, headers) or norm in self.allowed:
            return None
        return origin

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] == "http" and scope["method"] in STATE_CHANGING:
            origin = self._foreign(scope)
            if origin is not None:
                await _forbidden_http(send, origin)
                return
        elif scope["type"] == "websocket":
            origin = self._foreign(scope)
            if origin is not None:
                message = await receive()  # websocket.connect
                if message["type"] == "websocket.connect":
                    await send({"type": "websocket.close", "code": 1008,
                                "reason": f"origin {origin[:80]} is not allowed"})
                return
        await self.app(scope, receive, send)


async def _forbidden_http(send: Send, origin: str) -> None:
    body = json.dumps({"detail": f"Requests from the page at {origin[:200]} are not allowed: this server only "
                                 "accepts changes from its own pages (or an origin in KNEETRACK_ALLOWED_ORIGINS)."
                       }).encode()
    await send({"type": "http.response.start", "status": 403,
                "headers": [(b"content-type", b"application/json"), (b"content-length", str(len(body)).encode())]})
    await send({"type": "http.response.body", "body": body})


class SecurityHeaders:
    """Add the security headers to every HTTP answer (an answer's own value wins)."""

    def __init__(self, app: ASGIApp):
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return

        async def send_with_headers(message: Message) -> None:
            if message["type"] == "http.response.start":
                headers = list(message.get("headers", []))
                present = {name.lower() for name, _ in headers}
                headers.extend(h for h in SECURITY_HEADERS if h[0] not in present)
                message = {**message, "headers": headers}
            await send(message)

        await self.app(scope, receive, send_with_headers)
