"""Optional bearer-token authentication (ASGI middleware).

With ``Settings.token`` set (flag ``--token``, env ``RAYDUFF_TOKEN``) every request but
``GET``/``HEAD /health`` must carry ``Authorization: Bearer <token>``; anything else gets a
401 problem (``application/problem+json``, ``WWW-Authenticate: Bearer``). The token is
compared in constant time. Without a token nothing is checked, and ``rayduff serve`` binds
loopback unless told otherwise (and warns when told otherwise).
"""

from __future__ import annotations

import hmac

from service.problems import Problem

__all__ = ["BearerAuth", "OPEN_PATHS"]

#: Paths answered without a token (for health checks of orchestrators).
OPEN_PATHS = frozenset({"/health"})


class BearerAuth:
    def __init__(self, app, token: str):
        self.app = app
        self._expected = f"Bearer {token}".encode()

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http" or (scope.get("path") in OPEN_PATHS and scope.get("method") in ("GET", "HEAD")):
            return await self.app(scope, receive, send)
        given = b""
        for name, value in scope.get("headers") or []:
            if name == b"authorization":
                given = value
                break
        if given and hmac.compare_digest(given, self._expected):
            return await self.app(scope, receive, send)
        detail = ("this service needs a bearer token: send 'Authorization: Bearer <token>'" if not given
                  else "the bearer token is not valid")
        response = Problem(401, detail, type="urn:rayduff:problem:unauthorized", title="Unauthorized",
                           headers={"WWW-Authenticate": 'Bearer realm="rayduff"'}).response(scope.get("path"))
        await response(scope, receive, send)
