"""ASGI middleware: request bodies bounded while they arrive, and the headers that keep the
pages (which hold a coach's API key) from being framed, sniffed or scripted from elsewhere."""

from __future__ import annotations

import base64
import hashlib
import json
import re
from pathlib import Path
from typing import Any

from starlette.types import ASGIApp, Message, Receive, Scope, Send

from .errors import TooLarge

#: Room for the form fields and multipart framing around an upload.
FORM_SLACK = 1 << 20


class BodyLimit:
    """A body over its limit is refused with a 413 problem before it is read whole: by its
    declared length, or as soon as a chunked body passes the limit; never after it has been
    spooled to disk. JSON and other small bodies up to ``small`` bytes, multipart uploads
    up to ``upload`` bytes plus the form's framing."""

    def __init__(self, app: ASGIApp, *, upload: int, small: int) -> None:
        self.app, self.upload, self.small = app, upload, small

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        headers = {k.decode("latin-1").lower(): v.decode("latin-1") for k, v in scope["headers"]}
        kind = headers.get("content-type", "")
        # A form with a file, or a piece of a resumable upload (``PATCH /v1/uploads/{id}``).
        multipart = kind.startswith(("multipart/", "application/offset+octet-stream"))
        limit = self.upload + FORM_SLACK if multipart else self.small
        what = "upload" if multipart else "request body"
        declared = headers.get("content-length", "")
        if declared.isdigit() and int(declared) > limit:
            await _refuse(send, f"the {what} is {declared} bytes; the limit is {limit} bytes")
            return
        seen = 0

        async def bounded() -> Message:
            nonlocal seen
            message = await receive()
            if message["type"] == "http.request":
                seen += len(message.get("body", b""))
                if seen > limit:
                    raise TooLarge(f"the {what} passed the limit of {limit} bytes")
            return message

        await self.app(scope, bounded, send)


async def _refuse(send: Send, detail: str) -> None:
    body: dict[str, Any] = {
        "type": TooLarge.type, "title": TooLarge.title, "status": 413, "detail": detail,
        "field": None,
    }  # fmt: skip
    payload = json.dumps(body).encode()
    await send({
        "type": "http.response.start", "status": 413,
        "headers": [(b"content-type", b"application/problem+json"),
                    (b"content-length", str(len(payload)).encode()), (b"connection", b"close")],
    })  # fmt: skip
    await send({"type": "http.response.body", "body": payload})


def script_hashes(folder: Path) -> list[str]:
    """CSP sources for the inline scripts of the pages in ``folder`` (their SHA-256)."""
    sources = []
    for page in sorted(folder.glob("*.html")):
        for script in re.findall(r"<script>(.*?)</script>", page.read_text(), flags=re.S):
            digest = base64.b64encode(hashlib.sha256(script.encode()).digest()).decode()
            sources.append(f"'sha256-{digest}'")
    return sources


class SecurityHeaders:
    """``nosniff`` and no referrer on every response; on the pages, a content security policy
    that runs only their own scripts (by hash) and talks only to this service, and no framing
    by other sites."""

    def __init__(self, app: ASGIApp, *, pages: Path) -> None:
        self.app = app
        self.policy = "; ".join([
            "default-src 'self'",
            f"script-src {' '.join(script_hashes(pages))}",
            "style-src 'self' 'unsafe-inline'",
            "img-src 'self' data: blob:",
            "media-src 'self' blob:",
            "connect-src 'self'",
            "frame-ancestors 'none'",
            "base-uri 'none'",
            "form-action 'self'",
        ]).encode()  # fmt: skip

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        page = scope["path"].startswith("/pages/")

        async def with_headers(message: Message) -> None:
            if message["type"] == "http.response.start":
                headers = list(message.get("headers", []))
                headers += [(b"x-content-type-options", b"nosniff"),
                            (b"referrer-policy", b"no-referrer")]  # fmt: skip
                if page:
                    headers += [(b"content-security-policy", self.policy),
                                (b"x-frame-options", b"DENY")]  # fmt: skip
                message = {**message, "headers": headers}
            await send(message)

        await self.app(scope, receive, with_headers)
