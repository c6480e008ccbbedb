"""The service's users: named users, each with a token stored hashed, and admins, from a users file.

The users file (setting ``users_file``, env ``RAYDUFF_USERS_FILE``) is JSON::

    {"users": [{"name": "alice", "token_hash": "scrypt$16384$8$1$<salt>$<hash>", "admin": false}, ...]}

``rayduff users add NAME [--admin]`` makes a token, prints it once and writes its hash here
(:func:`add_user`); the token itself is kept nowhere. A hash is :func:`hashlib.scrypt` of the
token with a random 16-byte salt (both base64 in the entry), checked in constant time.

The single-token mode (setting ``token``, ``RAYDUFF_TOKEN``) is one admin user, :data:`TOKEN_USER`,
beside the file's users when both are set. Without either, nothing is checked and every request
is :data:`LOCAL`, an admin (the service then binds loopback: one person's machine).

DESIGN CHOICE: scrypt (n=2**14, r=8, p=1) costs ~40 ms of CPU, which a client polling its job
several times a second must not pay each time: a token once verified is remembered, by its
HMAC under a key made at start (so memory holds no token), and so is a wrong one, until the
file changes (its mtime and size are checked on every request, a ``stat``); then every token
is verified again, so a replaced (rotated) token stops working at once.
"""

from __future__ import annotations

import base64
import hashlib
import hmac
import json
import logging
import os
import re
import secrets
import threading
from dataclasses import dataclass
from pathlib import Path

__all__ = ["User", "LOCAL", "TOKEN_USER", "UsersFileError", "Directory", "hash_token", "verify_token", "new_token",
           "load_users", "add_user", "NAME_RULE", "RESERVED_NAMES"]


@dataclass(frozen=True)
class User:
    name: str
    admin: bool = False


#: Every request of a service without authentication (one person, loopback).
LOCAL = User("local", admin=True)
#: The user of the single-token mode (``RAYDUFF_TOKEN``).
TOKEN_USER = User("admin", admin=True)

#: A user name: what ``GET /jobs?owner=NAME`` takes and statusInfo's ``owner`` shows.
NAME_RULE = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,63}")
#: Names ``?owner=`` gives another meaning (``me``: the caller, ``all``: every job one may read).
RESERVED_NAMES = frozenset({"me", "all", TOKEN_USER.name, LOCAL.name})

log = logging.getLogger("rayduff.service")

_SCRYPT = {"n": 2**14, "r": 8, "p": 1}
_DKLEN = 32


class UsersFileError(ValueError):
    """A users file that cannot be used; the message says what is wrong, never a token or hash."""


def new_token() -> str:
    """A fresh token: 32 random bytes, URL-safe base64 (43 characters)."""
    return secrets.token_urlsafe(32)


def hash_token(token: str, *, salt: bytes | None = None) -> str:
    salt = salt if salt is not None else secrets.token_bytes(16)
    digest = hashlib.scrypt(token.encode(), salt=salt, dklen=_DKLEN, **_SCRYPT)
    b64 = base64.b64encode
    return f"scrypt${_SCRYPT['n']}${_SCRYPT['r']}${_SCRYPT['p']}${b64(salt).decode()}${b64(digest).decode()}"


def verify_token(token: str, stored: str) -> bool:
    """Whether ``token`` is the one ``stored`` (a :func:`hash_token` string) is the hash of."""
    try:
        scheme, n, r, p, salt, digest = stored.split("$")
        if scheme != "scrypt":
            return False
        want = base64.b64decode(digest, validate=True)
        got = hashlib.scrypt(token.encode(), salt=base64.b64decode(salt, validate=True), n=int(n), r=int(r),
                             p=int(p), dklen=len(want), maxmem=2**26)
    except (ValueError, TypeError):
        return False
    return hmac.compare_digest(got, want)


@dataclass(frozen=True)
class _Entry:
    user: User
    token_hash: str


def load_users(path: str | Path) -> list[_Entry]:
    """The users of the file at ``path``; :class:`UsersFileError` naming what is wrong."""
    path = Path(path)
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise UsersFileError(f"no such file: {path}") from None
    except OSError as exc:
        raise UsersFileError(f"cannot read {path}: {exc.strerror}") from None
    except ValueError as exc:
        raise UsersFileError(f"{path} is not JSON: {exc}") from None
    users = doc.get("users") if isinstance(doc, dict) else None
    if not isinstance(users, list):
        raise UsersFileError(f'{path}: must be a JSON object {{"users": [...]}}')
    out, seen = [], set()
    for i, item in enumerate(users):
        where = f"{path}: users[{i}]"
        if not isinstance(item, dict) or set(item) - {"name", "token_hash", "admin"}:
            raise UsersFileError(f"{where}: must be an object of name, token_hash and admin")
        name, hashed, admin = item.get("name"), item.get("token_hash"), item.get("admin", False)
        if not isinstance(name, str) or not NAME_RULE.fullmatch(name) or name in RESERVED_NAMES:
            raise UsersFileError(f"{where}.name: must be 1-64 letters, digits, '_', '.', '-' (not "
                                 f"{', '.join(sorted(RESERVED_NAMES))})")
        if name in seen:
            raise UsersFileError(f"{where}.name: {name!r} is there twice")
        if not isinstance(hashed, str) or not hashed.startswith("scrypt$") or hashed.count("$") != 5:
            raise UsersFileError(f"{where}.token_hash: must be a hash written by 'rayduff users add'")
        if not isinstance(admin, bool):
            raise UsersFileError(f"{where}.admin: must be true or false")
        seen.add(name)
        out.append(_Entry(User(name, admin), hashed))
    return out


def add_user(path: str | Path, name: str, *, admin: bool = False, replace: bool = False) -> str:
    """Add user ``name`` to the users file at ``path`` (made if missing) and return its new token,
    which is kept nowhere: only its hash is written. ``replace``: give an existing user a new token."""
    if not NAME_RULE.fullmatch(name) or name in RESERVED_NAMES:
        raise UsersFileError(f"name: must be 1-64 letters, digits, '_', '.', '-' (not {', '.join(sorted(RESERVED_NAMES))})")
    path = Path(path)
    entries = load_users(path) if path.exists() else []
    if any(e.user.name == name for e in entries) and not replace:
        raise UsersFileError(f"name: {name!r} is a user already (--replace gives it a new token)")
    token = new_token()
    entries = [e for e in entries if e.user.name != name] + [_Entry(User(name, admin), hash_token(token))]
    doc = {"users": [{"name": e.user.name, "token_hash": e.token_hash, "admin": e.user.admin} for e in entries]}
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{secrets.token_hex(4)}.tmp")
    # 0600: the hashes are no tokens, but nobody else needs to read them
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    with os.fdopen(fd, "w", encoding="utf-8") as f:
        json.dump(doc, f, indent=2)
        f.write("\n")
    os.replace(tmp, path)  # whole or not at all: a server reading it meanwhile sees the old or the new file
    return token


class Directory:
    """Who a token is: the users file's users (re-read when it changes) and the single token."""

    def __init__(self, users_file: str | Path | None = None, token: str | None = None):
        self._path = Path(users_file) if users_file else None
        self._token = token.encode() if token else None
        self._key = secrets.token_bytes(32)  # remembered tokens are kept as HMACs under it
        self._lock = threading.Lock()
        self._entries: list[_Entry] = []
        self._stamp: tuple | None = None
        self._known: dict[bytes, User | None] = {}
        self._reload()

    @property
    def enabled(self) -> bool:
        """Whether requests need a token (False: every request is :data:`LOCAL`)."""
        return self._path is not None or self._token is not None

    def _file_stamp(self) -> tuple | None:
        try:
            st = self._path.stat()  # type: ignore[union-attr]
        except OSError:
            return None
        return (st.st_mtime_ns, st.st_size, st.st_ino)

    def _reload(self) -> None:
        if self._path is None:
            return
        stamp = self._file_stamp()
        if stamp == self._stamp:
            return
        try:
            entries = load_users(self._path)
        except UsersFileError as exc:
            # a file being edited by hand may be broken for a moment: its last good users stay;
            # a file removed signs nobody in any more
            log.warning("users file: %s; %s", exc, "keeping its last users" if stamp is not None else "no users")
            entries = self._entries if stamp is not None else []
        with self._lock:
            self._entries, self._stamp, self._known = entries, stamp, {}

    def users(self) -> list[User]:
        self._reload()
        return [e.user for e in self._entries] + ([TOKEN_USER] if self._token else [])

    def by_name(self, name: str) -> User | None:
        """The user named ``name`` now (None: no longer one; a session of theirs ends then)."""
        return next((u for u in self.users() if u.name == name), None)

    def remembers(self, token: bytes) -> bool:
        """Whether :meth:`authenticate` answers ``token`` from memory (no scrypt to run)."""
        if not token or (self._token is not None and hmac.compare_digest(token, self._token)) or self._path is None:
            return True
        self._reload()
        with self._lock:
            return hmac.new(self._key, token, hashlib.sha256).digest() in self._known

    def authenticate(self, token: str | bytes) -> User | None:
        """The user whose token ``token`` is, or None."""
        raw = token.encode() if isinstance(token, str) else bytes(token)
        if not raw:
            return None
        if self._token is not None and hmac.compare_digest(raw, self._token):
            return TOKEN_USER
        if self._path is None:
            return None
        self._reload()
        mark = hmac.new(self._key, raw, hashlib.sha256).digest()
        with self._lock:
            if mark in self._known:
                return self._known[mark]
            entries = list(self._entries)
        try:
            text = raw.decode()
        except UnicodeDecodeError:
            text = None
        found = next((e.user for e in entries if text is not None and verify_token(text, e.token_hash)), None)
        with self._lock:
            # a wrong token is remembered too (until the file changes, which is the only way it can
            # become right), so repeating one costs a scrypt per user once, not on every request
            if len(self._known) > 10_000:  # bounded: a flood of tokens cannot grow it without end
                self._known.clear()
            self._known[mark] = found
        return found
