"""RFC 7807 problem details (``application/problem+json``) for every error the API returns.

* :class:`Problem` — raise it anywhere in a route; it becomes a problem response.
* FastAPI's own validation errors become 422 problems naming the field
  (``inputs.axes.F.num``); malformed JSON becomes 400.
* Starlette's HTTP errors (unknown route, wrong method) become problems with their status.
* Anything else is a bug of ours: a 500 problem without internals.

Every problem has ``type``, ``title``, ``status``, ``detail``; input problems add ``field``
(the dotted path of the first offending field) and ``errors`` (every one, ``field``,
``message`` and ``code`` each: the code is one of
:data:`rayduff_kernels.validation.ErrorCode`, for clients to branch on).

A problem's ``type`` is a name of :data:`TYPES` (or none: ``about:blank``); any other name is
refused with ``TypeError``, so that every type a client may see is in the one table.
"""

from __future__ import annotations

import logging
from typing import Any, Literal

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from starlette.exceptions import HTTPException as StarletteHTTPException

from rayduff_kernels.validation import ErrorCode, InputError, check_code, render_loc

__all__ = [
    "MEDIA_TYPE",
    "Problem",
    "problem_response",
    "install",
    "invalid_input",
    "from_input_error",
    "field_error",
    "OGC",
    "ProblemType",
    "TYPES",
]

log = logging.getLogger("rayduff.service")

MEDIA_TYPE = "application/problem+json"
OGC = "http://www.opengis.net/def/exceptions/ogcapi-processes-1/1.0/"
ProblemType = Literal["no-such-process", "no-such-job", "result-not-ready", "invalid-input", "malformed-json",
                      "too-large", "too-many-jobs", "not-implemented", "not-supported", "input-reference",
                      "range-not-satisfiable",
                      "computation-failed", "storage-failed", "job-failed", "not-found", "method-not-allowed",
                      "not-acceptable", "unauthorized", "forbidden", "over-budget", "over-quota", "rate-limited",
                      "unavailable", "server-error"]
#: Each problem type's URI (the ``type`` member).
TYPES: dict[ProblemType, str] = {
    "no-such-process": OGC + "no-such-process",
    "no-such-job": OGC + "no-such-job",
    "result-not-ready": OGC + "result-not-ready",
    "invalid-input": "urn:rayduff:problem:invalid-input",
    "malformed-json": "urn:rayduff:problem:malformed-json",
    "too-large": "urn:rayduff:problem:too-large",
    "too-many-jobs": "urn:rayduff:problem:too-many-jobs",
    "not-implemented": "urn:rayduff:problem:not-implemented",
    "not-supported": "urn:rayduff:problem:not-supported",
    "input-reference": "urn:rayduff:problem:input-reference",
    "range-not-satisfiable": "urn:rayduff:problem:range-not-satisfiable",
    "computation-failed": "urn:rayduff:problem:computation-failed",
    "storage-failed": "urn:rayduff:problem:storage-failed",
    "job-failed": "urn:rayduff:problem:job-failed",
    "not-found": "urn:rayduff:problem:not-found",
    "method-not-allowed": "urn:rayduff:problem:method-not-allowed",
    "not-acceptable": "urn:rayduff:problem:not-acceptable",
    "unauthorized": "urn:rayduff:problem:unauthorized",
    "forbidden": "urn:rayduff:problem:forbidden",
    "over-budget": "urn:rayduff:problem:over-budget",
    "over-quota": "urn:rayduff:problem:over-quota",
    "rate-limited": "urn:rayduff:problem:rate-limited",
    "unavailable": "urn:rayduff:problem:unavailable",
    "server-error": "urn:rayduff:problem:server-error",
}
_TITLES = {400: "Bad request", 403: "Forbidden", 404: "Not found", 405: "Method not allowed", 406: "Not acceptable",
           413: "Too large", 415: "Unsupported media type", 416: "Range not satisfiable", 422: "Invalid input",
           429: "Too many jobs", 500: "Internal server error", 501: "Not implemented", 503: "Service unavailable"}


def _type_uri(name: ProblemType | None) -> str:
    if name is None:
        return "about:blank"  # RFC 7807: a problem that the status alone describes
    try:
        return TYPES[name]
    except (KeyError, TypeError):
        raise TypeError(f"problem type {name!r} is not one of {', '.join(TYPES)}") from None


class Problem(Exception):
    def __init__(self, status: int, detail: str, *, type: ProblemType | None = None, title: str | None = None,
                 headers: dict[str, str] | None = None, **extra: Any):
        super().__init__(detail)
        self.status = int(status)
        self.detail = detail
        self.type = _type_uri(type)
        self.title = title or _TITLES.get(self.status, "Error")
        self.headers = headers or {}
        self.extra = extra

    def body(self, instance: str | None = None) -> dict[str, Any]:
        out = {"type": self.type, "title": self.title, "status": self.status, "detail": self.detail}
        if instance:
            out["instance"] = instance
        out.update(self.extra)
        return out

    def response(self, instance: str | None = None) -> JSONResponse:
        return JSONResponse(self.body(instance), status_code=self.status, media_type=MEDIA_TYPE, headers=self.headers)


def problem_response(status: int, detail: str, **kw: Any) -> JSONResponse:
    return Problem(status, detail, **kw).response()


def field_error(field: str | None, message: str, code: ErrorCode = "invalid_value") -> dict[str, Any]:
    """One member of a problem's ``errors``; ``TypeError`` for a code outside the set."""
    return {"field": field, "message": message, "code": check_code(code)}


def invalid_input(errors: list[tuple[str | None, str] | tuple[str | None, str, ErrorCode]], *, status: int = 422,
                  type: ProblemType = "invalid-input") -> Problem:
    """A problem listing ``(field, message)`` pairs (``(field, message, code)``: another code
    than ``invalid_value``); the first names the ``detail``."""
    first_field, first_msg = errors[0][:2]
    detail = f"{first_field}: {first_msg}" if first_field else first_msg
    return Problem(status, detail, type=type, field=first_field, errors=[field_error(*e) for e in errors])


def from_input_error(exc: InputError, *, status: int = 422, type: ProblemType = "invalid-input") -> Problem:
    """An :class:`~rayduff_kernels.validation.InputError` located in the request body → a problem
    naming its field (for a missing member, the object that lacks it; the detail names the member)
    and carrying its code."""
    where = render_loc(exc.field_loc)
    return Problem(status, str(exc), type=type, field=where or None,
                   errors=[field_error(where or None, exc.message, exc.code)])


def _loc_to_field(loc) -> str:
    """A pydantic error location (the request's envelope) as a dotted field path."""
    parts = list(loc)
    if parts and parts[0] in ("body", "query", "path", "header"):
        parts = parts[1:]
    return render_loc(tuple(int(p) if isinstance(p, str) and p.isdigit() else p for p in parts)) or "body"


#: pydantic's error types (the request's envelope) → the codes of InputError; others: invalid_value
_CODES: dict[str, ErrorCode] = {
    "missing": "missing", "extra_forbidden": "unknown_name",
    "greater_than": "out_of_range", "greater_than_equal": "out_of_range", "less_than": "out_of_range",
    "less_than_equal": "out_of_range", "too_short": "out_of_range", "too_long": "out_of_range",
}


def _message(err: dict[str, Any]) -> str:
    kind = err.get("type", "")
    msg = err.get("msg", "invalid")
    if kind == "extra_forbidden":
        return "unknown field"
    if kind in ("finite_number",):
        return "must be finite (got NaN or infinity)"
    if msg.startswith("Value error, "):
        msg = msg[len("Value error, "):]
    return msg[0].lower() + msg[1:] if msg else "invalid"


async def _validation_handler(request: Request, exc: RequestValidationError) -> JSONResponse:
    errs = list(exc.errors())
    if any(e.get("type") == "json_invalid" for e in errs):
        e = next(e for e in errs if e.get("type") == "json_invalid")
        pos = (e.get("ctx") or {}).get("error", "")
        return invalid_input([("body", f"malformed JSON{': ' + str(pos) if pos else ''}")], status=400,
                             type="malformed-json").response(str(request.url.path))
    found = []
    for e in errs:
        loc = tuple(e.get("loc", ()))
        message, code = _message(e), _CODES.get(e.get("type", ""), "invalid_value")
        if loc and loc[-1] == "[key]":  # a dict key refused (an axis name): name the key itself
            loc = loc[:-1]
            message, code = f"not allowed here ({message})", "not_allowed"
        found.append((_loc_to_field(loc), message, code))
    return invalid_input(found or [("body", "invalid request")]).response(str(request.url.path))


async def _problem_handler(request: Request, exc: Problem) -> JSONResponse:
    return exc.response(str(request.url.path))


async def _http_handler(request: Request, exc: StarletteHTTPException) -> JSONResponse:
    status = exc.status_code
    kind = {404: "not-found", 405: "method-not-allowed"}.get(status)
    detail = exc.detail if isinstance(exc.detail, str) else _TITLES.get(status, "error")
    if status == 404 and detail == "Not Found":
        detail = f"no such resource: {request.url.path}"
    headers = dict(exc.headers or {})
    if status == 405:  # Allow names the methods of every route on this path, not only the first one's
        headers["Allow"] = ", ".join(_allowed_methods(request)) or headers.get("Allow", "")
    return Problem(status, detail, type=kind, headers=headers).response(str(request.url.path))


def _allowed_methods(request: Request) -> list[str]:
    from starlette.routing import Match

    def routes(items):
        for route in items:
            inner = getattr(route, "original_router", None)  # FastAPI's included routers (no prefixes here)
            if inner is not None:
                yield from routes(inner.routes)
            else:
                yield route

    methods: set[str] = set()
    for route in routes(request.app.router.routes):
        if not getattr(route, "methods", None):
            continue
        match, _ = route.matches(request.scope)
        if match != Match.NONE:
            methods |= set(route.methods)
    return sorted(methods)


async def _server_error(request: Request, exc: Exception) -> JSONResponse:
    log.exception("unhandled error on %s %s", request.method, request.url.path)
    return Problem(500, "internal error; the server log has the details", type="server-error").response(str(request.url.path))


def install(app: FastAPI) -> None:
    app.add_exception_handler(Problem, _problem_handler)
    app.add_exception_handler(RequestValidationError, _validation_handler)
    app.add_exception_handler(StarletteHTTPException, _http_handler)
    app.add_exception_handler(Exception, _server_error)
