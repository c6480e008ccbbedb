"""A per-client rate limit on submissions (ASGI middleware): ``POST /processes/{kind}/execution``
beyond ``submit_burst`` at once and ``submit_rate`` a minute is answered 429 ``rate-limited``
with ``Retry-After`` (the seconds until the next one is allowed; ``rayduff.Client`` honours it).

A client is its user (``scope["user"]``, :mod:`service.auth`; it runs inside that middleware),
or its address for the single-token mode's one user. A service without authentication (one
person's, on loopback) has no limit (:mod:`service.app`). Only submissions are counted; status
polls, result reads and the web page are not.

DESIGN CHOICE: a token bucket of a dozen lines, not the ``limits`` library (or slowapi over it):
neither is installed here, and slowapi limits by a decorator on each route, which the execution
routes (one per kind, built in a loop, another engineer's module) would all need, and answers its
own error body where this service answers problem+json. One bucket per client in this process's
memory, as the service is one process.
"""

from __future__ import annotations

import math
import threading
import time

from service.problems import Problem
from service.route_path import route_path
from service.users import TOKEN_USER, User

__all__ = ["SubmitRateLimit", "TokenBucket"]


class TokenBucket:
    """``burst`` tokens, refilled at ``rate_per_s``; :meth:`take` spends one or says how long to wait."""

    def __init__(self, rate_per_s: float, burst: int, clock=time.monotonic):
        self.rate, self.burst, self._clock = float(rate_per_s), int(burst), clock
        self._lock = threading.Lock()
        self._state: dict[str, tuple[float, float]] = {}  # client → (tokens, when)

    def take(self, client: str) -> float:
        """0 if ``client`` may go now (a token spent), else the seconds until it may."""
        now = self._clock()
        with self._lock:
            tokens, then = self._state.get(client, (float(self.burst), now))
            tokens = min(float(self.burst), tokens + (now - then) * self.rate)
            if tokens >= 1.0:
                self._state[client] = (tokens - 1.0, now)
                return 0.0
            self._state[client] = (tokens, now)
            if len(self._state) > 100_000:  # bounded: forget the idle (their buckets are full again)
                self._state = {c: v for c, v in self._state.items() if now - v[1] < self.burst / self.rate}
            return (1.0 - tokens) / self.rate


class SubmitRateLimit:
    def __init__(self, app, rate_per_minute: int, burst: int):
        self.app = app
        self.bucket = TokenBucket(rate_per_minute / 60.0, burst)

    async def __call__(self, scope, receive, send):
        path = route_path(scope) if scope["type"] == "http" else ""  # less a proxy's prefix (--root-path)
        if scope.get("method") != "POST" or not (path.startswith("/processes/") and path.endswith("/execution")):
            return await self.app(scope, receive, send)
        user = scope.get("user")
        shared_name = not isinstance(user, User) or user == TOKEN_USER  # the single token: told apart by address
        client = f"addr:{(scope.get('client') or ('?', 0))[0]}" if shared_name else f"user:{user.name}"
        wait = self.bucket.take(client)
        if wait <= 0:
            return await self.app(scope, receive, send)
        retry = max(1, math.ceil(wait))
        response = Problem(429, f"too many submissions: at most {self.bucket.burst} at once and "
                                f"{self.bucket.rate * 60:g} a minute per client; retry in {retry} s",
                           type="rate-limited", title="Too many requests", headers={"Retry-After": str(retry)},
                           retryAfter=retry).response(scope.get("path"))
        await response(scope, receive, send)
