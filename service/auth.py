"""Optional bearer-token authentication (ASGI middleware): who each request is.

With ``Settings.token`` set (flag ``--token``, env ``RAYDUFF_TOKEN``) or a users file
(``Settings.users_file``, :mod:`service.users`) every request but ``GET``/``HEAD /health`` must
carry a user's token, and the request's user goes into ``scope["user"]`` (a
:class:`~service.users.User`; :mod:`service.access` decides what it may do). Without either,
every request is :data:`~service.users.LOCAL`, an admin. Otherwise a request without a token gets a 401 problem
(``application/problem+json``, ``WWW-Authenticate: Bearer``). Tokens are compared in constant
time (a users file's against their scrypt hashes). Without a token nothing is checked, and ``rayduff serve`` binds loopback unless told
otherwise (and warns when told otherwise).

Programs send ``Authorization: Bearer <token>``. A browser cannot add that header to a page
load or an ``<img>``, so the web page signs in once: ``GET /?token=<token>`` answers a redirect
to ``/`` that sets the token as a cookie (``HttpOnly``, ``SameSite=Strict``: scripts cannot read
it and other sites' pages cannot send it), and the cookie is accepted like the header.
DESIGN CHOICE: the page itself stays behind the token too ("everything but /health"), rather
than serving its shell to anyone.
"""

from __future__ import annotations

import asyncio
from urllib.parse import parse_qs

from service.problems import Problem
from service.users import LOCAL, Directory

__all__ = ["BearerAuth", "OPEN_PATHS", "COOKIE", "document_bearer"]

#: Paths answered without a token (for health checks of orchestrators).
OPEN_PATHS = frozenset({"/health"})

#: The cookie the web page's sign-in sets.
COOKIE = "rayduff_token"


def _cookie(headers, name: str) -> bytes:
    for key, value in headers:
        if key != b"cookie":
            continue
        for part in value.split(b";"):
            k, _, v = part.strip().partition(b"=")
            if k == name.encode():
                return v
    return b""


class BearerAuth:
    def __init__(self, app, directory: Directory):
        self.app = app
        self._directory = directory

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        if not self._directory.enabled:
            scope["user"] = LOCAL
            return await self.app(scope, receive, send)
        if scope.get("path") in OPEN_PATHS and scope.get("method") in ("GET", "HEAD"):
            return await self.app(scope, receive, send)
        headers = scope.get("headers") or []
        given = next((value for name, value in headers if name == b"authorization"), b"")
        scheme, _, offered_token = given.partition(b" ")
        user = await self._user(offered_token) if scheme == b"Bearer" else None
        user = user or await self._user(_cookie(headers, COOKIE))
        if user is not None:
            scope["user"] = user
            return await self.app(scope, receive, send)
        if scope.get("path") == "/" and scope.get("method") == "GET":
            query = parse_qs((scope.get("query_string") or b"").decode("latin-1"))
            offered = (query.get("token") or [""])[0].encode()
            if self._directory.authenticate(offered) is not None:
                return await self._sign_in(send, offered)
            if offered:
                given = offered  # a wrong token in the query: say so below
        detail = ("this service needs a bearer token: send 'Authorization: Bearer <token>' (a browser: open "
                  "/?token=<token> once)" if not given else "the bearer token is not valid")
        response = Problem(401, detail, type="unauthorized", title="Unauthorized",
                           headers={"WWW-Authenticate": 'Bearer realm="rayduff"'}).response(scope.get("path"))
        await response(scope, receive, send)

    async def _user(self, token: bytes):
        if self._directory.remembers(token):
            return self._directory.authenticate(token)
        # a token not seen before costs a scrypt per user (~40 ms each): not in the event loop
        return await asyncio.to_thread(self._directory.authenticate, token)

    async def _sign_in(self, send, token: bytes) -> None:
        cookie = b"%s=%s; Path=/; HttpOnly; SameSite=Strict" % (COOKIE.encode(), token)
        await send({"type": "http.response.start", "status": 303, "headers": [
            (b"location", b"/"), (b"set-cookie", cookie), (b"cache-control", b"no-store"), (b"content-length", b"0"),
        ]})
        await send({"type": "http.response.body", "body": b""})


def document_bearer(app) -> None:
    """Declare the bearer scheme in ``app``'s OpenAPI document: required everywhere but
    :data:`OPEN_PATHS`, so generated clients and API explorers send the token."""
    build = app.openapi

    def openapi():
        if app.openapi_schema:
            return app.openapi_schema
        schema = build()
        schema.setdefault("components", {}).setdefault("securitySchemes", {})["bearer"] = {
            "type": "http", "scheme": "bearer",
            "description": "the token the server was started with (--token, RAYDUFF_TOKEN)",
        }
        schema["security"] = [{"bearer": []}]
        for path in OPEN_PATHS:
            for operation in schema.get("paths", {}).get(path, {}).values():
                operation["security"] = []
        app.openapi_schema = schema
        return schema

    app.openapi = openapi
