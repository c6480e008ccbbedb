"""ASGI middleware answering only requests for the host names the service is published under
(``RAYDUFF_TRUSTED_HOSTS``), refusing any other ``Host`` with a 400 problem naming the header.

Links and ``Location`` headers are built from the request's ``Host`` (``request.base_url``), so
a service that answered any ``Host`` would hand out links to wherever a client (or a poisoned
cache in front of it) said it was.

DESIGN CHOICE: the check is Starlette's :class:`~starlette.middleware.trustedhost.TrustedHostMiddleware`
(exact names, ``*.example.org`` wildcards, the port ignored), not one of ours; only its refusal,
a plain-text 400, is answered as this service's problem (``application/problem+json``, field
``Host``): the middleware calls the app for a trusted host, and a response it starts without
having called it is its refusal.
"""

from __future__ import annotations

from starlette.middleware.trustedhost import TrustedHostMiddleware

from service.problems import Problem

__all__ = ["TrustedHosts"]

_PASSED = "rayduff.trusted_host"


class TrustedHosts:
    def __init__(self, app, allowed_hosts: list[str]):
        self.app = app
        self.allowed_hosts = list(allowed_hosts)
        self._check = TrustedHostMiddleware(self._trusted, allowed_hosts=self.allowed_hosts, www_redirect=False)

    async def _trusted(self, scope, receive, send):
        scope[_PASSED] = True
        await self.app(scope, receive, send)

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            return await self._check(scope, receive, send)
        refused = False

        async def answer(message):
            nonlocal refused
            if scope.get(_PASSED):
                return await send(message)
            if not refused:  # the middleware's own refusal: ours instead, its body dropped
                refused = True
                host = dict(scope.get("headers") or []).get(b"host", b"").decode("latin-1")
                problem = Problem(400, f"Host: {host!r} is not a host name this service answers to",
                                  type="invalid-input", field="Host")
                await problem.response(scope.get("path"))(scope, receive, send)

        await self._check(scope, receive, answer)
