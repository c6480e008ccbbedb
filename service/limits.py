"""ASGI middleware refusing request bodies larger than the configured limit with a 413 problem.

It checks ``Content-Length`` first and also counts the bytes of bodies sent without one
(chunked), so no body larger than the limit is ever read into memory.
"""

from __future__ import annotations

from service.problems import Problem

__all__ = ["BodyLimit"]


class _TooLarge(Exception):
    pass


class BodyLimit:
    def __init__(self, app, max_bytes: int):
        self.app = app
        self.max_bytes = int(max_bytes)

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        for name, value in scope.get("headers") or []:
            if name == b"content-length":
                try:
                    length = int(value)
                except ValueError:
                    length = -1
                if length < 0 or length > self.max_bytes:
                    return await self._refuse(scope, send, length)
        seen = 0
        started = False
        over = False

        async def counting_receive():
            nonlocal seen, over
            message = await receive()
            if message["type"] == "http.request":
                seen += len(message.get("body", b""))
                if seen > self.max_bytes:
                    over = True
                    raise _TooLarge()
            return message

        async def tracking_send(message):
            nonlocal started
            if over:
                # the app caught _TooLarge while reading the body (FastAPI answers it as a 400
                # parse error): answer 413 instead, once, and drop the app's own response
                if not started:
                    started = True
                    await self._refuse(scope, send, seen)
                return
            if message["type"] == "http.response.start":
                started = True
            await send(message)

        try:
            await self.app(scope, counting_receive, tracking_send)
        except _TooLarge:
            if not started:
                await self._refuse(scope, send, seen)

    async def _refuse(self, scope, send, length):
        detail = (f"the request body ({length} bytes) is larger than this service's limit of {self.max_bytes} bytes"
                  if length >= 0 else "the request has an invalid Content-Length")
        status = 413 if length >= 0 else 400
        response = Problem(status, detail, type="too-large" if status == 413 else None, field="body").response(scope.get("path"))
        await response(scope, _drain, send)


async def _drain():
    return {"type": "http.disconnect"}
