"""Credentials kept out of the server's log: the access log's request line with a ``token`` query
value blanked.

The service never takes a token in a URL (programs send a header, browsers sign in by a form:
:mod:`service.auth`), but a user may still type one there, e.g. the ``/?token=...`` of older
versions; uvicorn's access log would then keep it. :func:`install` adds a filter to the
``uvicorn.access`` logger that replaces the value of every ``token``, ``access_token`` or
``session`` query parameter of the logged path by ``REDACTED`` (the request itself is refused
all the same: 401).
"""

from __future__ import annotations

import logging
import re

__all__ = ["install", "redact", "RedactCredentials"]

_SECRET_QUERY = re.compile(r"(?i)([?&](?:token|access_token|session)=)[^&#\s\"]*")


def redact(text: str) -> str:
    return _SECRET_QUERY.sub(r"\1REDACTED", text)


class RedactCredentials(logging.Filter):
    def filter(self, record: logging.LogRecord) -> bool:
        if isinstance(record.args, tuple):
            record.args = tuple(redact(a) if isinstance(a, str) else a for a in record.args)
        elif isinstance(record.msg, str):
            record.msg = redact(record.msg)
        return True


def install() -> None:
    """Add the filter to uvicorn's access logger (once, however often it is called)."""
    access = logging.getLogger("uvicorn.access")
    if not any(isinstance(f, RedactCredentials) for f in access.filters):
        access.addFilter(RedactCredentials())
