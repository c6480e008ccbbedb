"""Optional bearer-token authentication (ASGI middleware): who each request is.

With ``Settings.token`` set (flag ``--token``, env ``RAYDUFF_TOKEN``) or a users file
(``Settings.users_file``, :mod:`service.users`) every request but ``GET``/``HEAD /health`` and
the sign-in form must carry a user's token or a web session, and the request's user goes into
``scope["user"]`` (a :class:`~service.users.User`; :mod:`service.access` decides what it may
do). Without either, every request is :data:`~service.users.LOCAL`, an admin, and ``rayduff
serve`` binds loopback unless told otherwise (and warns when told otherwise). Otherwise a request
without credentials gets a 401 problem (``application/problem+json``, ``WWW-Authenticate:
Bearer``); tokens are compared in constant time (a users file's against their scrypt hashes).

Programs send ``Authorization: Bearer <token>``. A browser cannot add that header to a page
load or an ``<img>``, so the web page signs in by a form: ``POST /sign-in`` with the token in the
body (:mod:`service.routes.sign_in`) makes a session (:mod:`service.sessions`) whose opaque id
comes back as an ``HttpOnly``, ``SameSite=Strict`` cookie, accepted here like the header. A
browser's page load without a session is sent to that form. The token is never in a URL (so
in no access log line and no browser history), never in a cookie, never in the page's storage.
DESIGN CHOICE: the page itself stays behind the sign-in too ("everything but /health and the
form"), rather than serving its shell to anyone.
"""

from __future__ import annotations

import asyncio

from service.problems import Problem
from service.route_path import route_path
from service.sessions import COOKIE, Sessions
from service.users import LOCAL, Directory

__all__ = ["BearerAuth", "OPEN_PATHS", "SIGN_IN", "SIGN_OUT", "COOKIE", "cookie_value", "document_bearer"]

#: Paths answered without a token (for health checks of orchestrators).
OPEN_PATHS = frozenset({"/health"})
#: The sign-in form (GET) and its submission (POST), and the sign-out, open to everyone.
SIGN_IN, SIGN_OUT = "/sign-in", "/sign-out"
_OPEN = {(path, method) for path in OPEN_PATHS for method in ("GET", "HEAD")} | {
    (SIGN_IN, "GET"), (SIGN_IN, "HEAD"), (SIGN_IN, "POST"), (SIGN_OUT, "POST")}


def cookie_value(headers, name: str = COOKIE) -> bytes:
    """The value of cookie ``name`` in ASGI ``headers`` (b"" if none)."""
    for key, value in headers:
        if key != b"cookie":
            continue
        for part in value.split(b";"):
            k, _, v = part.strip().partition(b"=")
            if k == name.encode():
                return v
    return b""


class BearerAuth:
    def __init__(self, app, directory: Directory, sessions: Sessions):
        self.app = app
        self._directory = directory
        self._sessions = sessions

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        if not self._directory.enabled:
            scope["user"] = LOCAL
            return await self.app(scope, receive, send)
        path = route_path(scope)  # under a proxy's prefix too (--root-path): /rayduff/health is /health
        if (path, scope.get("method")) in _OPEN:
            return await self.app(scope, receive, send)
        headers = scope.get("headers") or []
        given = next((value for name, value in headers if name == b"authorization"), b"")
        scheme, _, offered = given.partition(b" ")
        user = await self._user(offered) if scheme == b"Bearer" else None
        if user is None and not given:
            name = self._sessions.user(cookie_value(headers))
            user = self._directory.by_name(name) if name else None
        if user is not None:
            scope["user"] = user
            return await self.app(scope, receive, send)
        accept = next((value for name, value in headers if name == b"accept"), b"")
        if path == "/" and scope.get("method") == "GET" and b"text/html" in accept:
            return await _redirect(send, scope.get("root_path", "") + SIGN_IN)  # a browser's page load: to the form
        detail = ("this service needs a bearer token: send 'Authorization: Bearer <token>' (a browser: sign in "
                  f"at {SIGN_IN})" if not given else "the bearer token is not valid")
        response = Problem(401, detail, type="unauthorized", title="Unauthorized",
                           headers={"WWW-Authenticate": 'Bearer realm="rayduff"'}).response(scope.get("path"))
        await response(scope, receive, send)

    async def _user(self, token: bytes):
        if self._directory.remembers(token):
            return self._directory.authenticate(token)
        # a token not seen before costs a scrypt per user (~40 ms each): not in the event loop
        return await asyncio.to_thread(self._directory.authenticate, token)


async def _redirect(send, location: str) -> None:
    await send({"type": "http.response.start", "status": 303, "headers": [
        (b"location", location.encode()), (b"cache-control", b"no-store"), (b"content-length", b"0"),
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
            "description": "a user's token (users file, rayduff users add) or the token the server was started "
                           "with (--token, RAYDUFF_TOKEN)",
        }
        schema["security"] = [{"bearer": []}]
        for path in (*OPEN_PATHS, SIGN_IN, SIGN_OUT):
            for operation in schema.get("paths", {}).get(path, {}).values():
                operation["security"] = []
        app.openapi_schema = schema
        return schema

    app.openapi = openapi
