"""Execute-request inputs given by reference (``{"href": URL}``): fetched once, as JSON, bounded.

OGC API - Processes 1.0 /req/core/process-execute-inputs: a server supports input values given
in-line and by reference; /req/core/process-execute-input-validation: a referenced value is
resolved, then validated as if it had been given in-line. The route replaces each reference by
the value it names before the inputs are validated again (:func:`resolve_inputs`).

DESIGN CHOICE: only ``http``/``https`` URLs; redirects are not followed (the URL a client names
is the one fetched); at most ``max_bytes`` are read (the service's request-size limit, so a
reference cannot smuggle in a larger request than a body could) within :data:`TIMEOUT_S`; the
value must be JSON. A reference is fetched by the API process on behalf of whoever may submit
jobs: the token holders when the service has a token, else whoever reaches its loopback port.
"""

from __future__ import annotations

import json
from typing import Any

import httpx

from rayduff_kernels.validation import ErrorCode
from service.problems import Problem, field_error

__all__ = ["TIMEOUT_S", "fetch_reference"]

#: Longest a reference's fetch may take, connection and reading together (seconds).
TIMEOUT_S = 10.0

_JSON_TYPES = ("application/json", "text/json")


def _refused(field: str, message: str, status: int = 422, code: ErrorCode = "invalid_value") -> Problem:
    return Problem(status, f"{field}: {message}", type="input-reference", field=field,
                   errors=[field_error(field, message, code)])


def fetch_reference(name: str, href: str, media_type: str | None, *, max_bytes: int) -> Any:
    """The JSON value at ``href`` (input ``name``); a 422 problem naming ``inputs.NAME.href``
    when it cannot be had (not http(s), unreachable, an error status, too large, not JSON)."""
    field = f"inputs.{name}.href"
    if media_type is not None and media_type.split(";")[0].strip().lower() not in _JSON_TYPES:
        raise _refused(f"inputs.{name}.type", f"this input is JSON; a reference of type {media_type!r} cannot be read")
    url = httpx.URL(href) if href.startswith(("http://", "https://")) else None
    if url is None or not url.host:
        raise _refused(field, f"an input by reference needs an http or https URL, got {href!r}")
    try:
        with httpx.stream("GET", url, timeout=TIMEOUT_S, follow_redirects=False,
                          headers={"Accept": "application/json"}) as r:
            if r.status_code != 200:
                raise _refused(field, f"fetching {href} answered HTTP {r.status_code}, not 200")
            body = bytearray()
            for part in r.iter_bytes():
                body += part
                if len(body) > max_bytes:
                    raise _refused(field, f"the value at {href} is larger than this service's limit of {max_bytes} bytes",
                                   status=413, code="too_large")
    except httpx.HTTPError as exc:
        raise _refused(field, f"could not fetch {href}: {type(exc).__name__}: {exc}") from None
    try:
        return json.loads(bytes(body))
    except ValueError as exc:
        raise _refused(field, f"the value at {href} is not JSON ({exc})") from None
