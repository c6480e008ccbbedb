"""Web sessions: an opaque random id per signed-in browser, kept in memory hashed, with an expiry.

``POST /sign-in`` (:mod:`service.routes.sign_in`) checks the token a user typed into the form and
makes a session: 32 random bytes (URL-safe base64), sent once as the ``rayduff_session`` cookie
(``HttpOnly``, ``SameSite=Strict``, ``Secure`` under https, ``Max-Age`` = the ``session_ttl``
setting); this process keeps only its SHA-256, the user's name and the expiry. ``POST /sign-out``
ends it. The token itself is never kept, never in a cookie, a URL or a log line.

DESIGN CHOICE: in memory, not in the ledger: a restart signs every browser out (they sign in
again, a form away), and nothing on disk can be replayed. The id is looked up by its hash, so
a dump of this process's memory holds no id either; a plain SHA-256 suffices for 256 random
bits (nothing to guess, unlike a token a person chose).
"""

from __future__ import annotations

import hashlib
import secrets
import threading
import time
from dataclasses import dataclass

__all__ = ["Sessions", "COOKIE"]

#: The session cookie's name.
COOKIE = "rayduff_session"


@dataclass(frozen=True)
class _Session:
    user: str
    expires: float


def _digest(session_id: str | bytes) -> bytes:
    raw = session_id.encode() if isinstance(session_id, str) else bytes(session_id)
    return hashlib.sha256(raw).digest()


class Sessions:
    def __init__(self, ttl_s: float, clock=time.monotonic):
        self.ttl_s = float(ttl_s)
        self._clock = clock
        self._lock = threading.Lock()
        self._by_hash: dict[bytes, _Session] = {}

    def create(self, user: str) -> str:
        """A new session of ``user``; returns its id (the cookie's value), kept nowhere else."""
        session_id = secrets.token_urlsafe(32)
        now = self._clock()
        with self._lock:
            for gone in [k for k, s in self._by_hash.items() if s.expires <= now]:  # expired ones go here
                del self._by_hash[gone]
            self._by_hash[_digest(session_id)] = _Session(user, now + self.ttl_s)
        return session_id

    def user(self, session_id: str | bytes) -> str | None:
        """The user of a live session, or None (unknown or expired; an expired one is forgotten)."""
        if not session_id:
            return None
        key = _digest(session_id)
        with self._lock:
            found = self._by_hash.get(key)
            if found is not None and found.expires <= self._clock():
                del self._by_hash[key]
                found = None
        return found.user if found else None

    def end(self, session_id: str | bytes) -> None:
        if session_id:
            with self._lock:
                self._by_hash.pop(_digest(session_id), None)

    def __len__(self) -> int:
        return len(self._by_hash)
