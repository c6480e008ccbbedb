"""The ``Prefer`` request header (RFC 7240) as the execution route reads it.

RFC 7240 section 2: ``Prefer`` is a comma-separated list of preferences, each a token with an
optional ``=`` value and ``;`` parameters; tokens are case-insensitive; a preference given more
than once counts at its first instance only; a value may be a quoted-string. Section 4.3:
``wait=delta-seconds`` asks the server to answer within that many seconds.

DESIGN CHOICE: a ``wait`` whose value is not delta-seconds (``wait=abc``, ``wait=-1``, ``wait``
with no value) is ignored, not refused: RFC 7240 section 2 has a server that cannot comply with a
preference "MUST ignore" it "and continue processing instead of signaling an error". The request
is then answered as if it had not asked to wait (201, asynchronous), and ``Preference-Applied``
never names ``wait``, which is how the client learns it was not applied.
"""

from __future__ import annotations

from typing import Iterable

__all__ = ["preferences", "wait_seconds"]


def preferences(values: Iterable[str]) -> dict[str, str | None]:
    """Token (lower case) → its value (unquoted; None when it has none), from the ``Prefer``
    header ``values`` (a request may send the header more than once); first instance wins."""
    out: dict[str, str | None] = {}
    for value in values:
        for pref in value.split(","):
            head = pref.split(";", 1)[0]
            token, eq, raw = head.partition("=")
            token = token.strip().lower()
            if not token or token in out:
                continue
            raw = raw.strip()
            if len(raw) >= 2 and raw[0] == raw[-1] == '"':
                raw = raw[1:-1]
            out[token] = raw if eq and raw else None  # "an empty value is no value" (RFC 7240 section 2)
    return out


def wait_seconds(prefs: dict[str, str | None]) -> int | None:
    """The ``wait`` preference's delta-seconds, or None when it is absent or not delta-seconds
    (1*DIGIT, RFC 9111 section 1.2.2) and so to be ignored."""
    raw = prefs.get("wait")
    if raw is None or not raw.isascii() or not raw.isdigit():
        return None
    return int(raw)
