"""Optional bearer-token authentication (ASGI middleware).

With ``Settings.token`` set (flag ``--token``, env ``RAYDUFF_TOKEN``) every request but
``GET``/``HEAD /health`` must carry the token; anything else gets a 401 problem
(``application/problem+json``, ``WWW-Authenticate: Bearer``). The token is compared in constant
time. Without a token nothing is checked, and ``rayduff serve`` binds loopback unless told
otherwise (and warns when told otherwise).

Programs send ``Authorization: Bearer <token>``. A browser cannot add that header to a page
load or an ``<img>``, so the web page signs in once: ``GET /?token=<token>`` answers a redirect
to ``/`` that sets the token as a cookie (``HttpOnly``, ``SameSite=Strict``: scripts cannot read
it and other sites' pages cannot send it), and the cookie is accepted like the header.
DESIGN CHOICE: the page itself stays behind the token too ("everything but /health"), rather
than serving its shell to anyone.
"""

from __future__ import annotations

import hmac
from urllib.parse import parse_qs

from service.problems import Problem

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
    def __init__(self, app, token: str):
        self.app = app
        self._token = token.encode()
        self._expected = b"Bearer " + self._token

    def _valid(self, given: bytes, expected: bytes) -> bool:
        return bool(given) and hmac.compare_digest(given, expected)

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http" or (scope.get("path") in OPEN_PATHS and scope.get("method") in ("GET", "HEAD")):
            return await self.app(scope, receive, send)
        headers = scope.get("headers") or []
        given = next((value for name, value in headers if name == b"authorization"), b"")
        if self._valid(given, self._expected) or self._valid(_cookie(headers, COOKIE), self._token):
            return await self.app(scope, receive, send)
        if scope.get("path") == "/" and scope.get("method") == "GET":
            query = parse_qs((scope.get("query_string") or b"").decode("latin-1"))
            offered = (query.get("token") or [""])[0].encode()
            if self._valid(offered, self._token):
                return await self._sign_in(send)
            if offered:
                given = offered  # a wrong token in the query: say so below
        detail = ("this service needs a bearer token: send 'Authorization: Bearer <token>' (a browser: open "
                  "/?token=<token> once)" if not given else "the bearer token is not valid")
        response = Problem(401, detail, type="unauthorized", title="Unauthorized",
                           headers={"WWW-Authenticate": 'Bearer realm="rayduff"'}).response(scope.get("path"))
        await response(scope, receive, send)

    async def _sign_in(self, send) -> None:
        cookie = b"%s=%s; Path=/; HttpOnly; SameSite=Strict" % (COOKIE.encode(), self._token)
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
