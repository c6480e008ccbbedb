"""``GET``/``POST /sign-in`` (the web page's sign-in form) and ``POST /sign-out``.

``POST /sign-in`` takes the token as the form field ``token`` (``application/x-www-form-urlencoded``:
in the body, never in a URL) and answers ``303`` to the page, setting the session cookie
(:mod:`service.sessions`: an opaque id, ``HttpOnly``, ``SameSite=Strict``, ``Max-Age`` the
``session_ttl`` setting, ``Secure`` when the request came by https, ``Path`` the service's root:
its prefix behind a reverse proxy, so that the cookie goes to no other application of that host).
A wrong or missing token is a 4xx naming the field ``token``: the form again with the reason for
a browser, a problem for anyone else. ``POST /sign-out`` ends the session and clears the cookie. Both refuse a request
whose ``Origin`` is another site's (403): a page elsewhere cannot sign a browser in as someone
else, nor out.

DESIGN CHOICE: the one form field is parsed with the standard library (``urllib.parse``), not
FastAPI's ``Form``, which needs python-multipart, a dependency for one field of one route.
"""

from __future__ import annotations

import asyncio
import html
from pathlib import Path
from urllib.parse import parse_qs

from fastapi import APIRouter, Request
from fastapi.responses import HTMLResponse, Response

from rayduff_kernels.validation import ErrorCode
from service.auth import SIGN_IN, SIGN_OUT, cookie_value
from service.problems import Problem, field_error, invalid_input
from service.schemas import problem_responses
from service.sessions import COOKIE

from .common import state
from .landing import negotiate

__all__ = ["router"]

router = APIRouter(tags=["sign-in"])
#: The form (a file of the web page's folder, read here so the API needs nothing else of the page).
PAGE = Path(__file__).resolve().parent.parent / "static" / "sign-in.html"
FORM = "application/x-www-form-urlencoded"


def _form(error: str = "", status: int = 200) -> HTMLResponse:
    page = PAGE.read_text(encoding="utf-8").replace("<!--error-->", html.escape(error))
    return HTMLResponse(page, status_code=status, headers={"Cache-Control": "no-store"})


def _same_origin(request: Request) -> None:
    """Refuse a form posted by another site's page: its ``Origin`` (when the browser names one), or
    the browser's own ``Sec-Fetch-Site`` verdict (sent also where ``Origin`` is ``null``)."""
    origin = request.headers.get("origin")
    ours = f"{request.url.scheme}://{request.url.netloc}"  # an origin has no path: not base_url, which has a proxy's prefix
    if origin not in (None, "null") and origin.rstrip("/") != ours:
        raise Problem(403, f"Origin: a sign-in or sign-out from another site ({origin}) is refused",
                      type="forbidden", field="Origin")
    if request.headers.get("sec-fetch-site") in ("cross-site", "same-site"):
        raise Problem(403, "Sec-Fetch-Site: a sign-in or sign-out from another site is refused",
                      type="forbidden", field="Sec-Fetch-Site")


def _refuse(request: Request, status: int, reason: str, code: ErrorCode = "invalid_value") -> Response:
    if negotiate(request.headers.get("accept")) == "html":
        return _form(reason, status)
    if status == 401:
        problem = Problem(401, f"token: {reason}", type="unauthorized", title="Unauthorized", field="token",
                          errors=[field_error("token", reason)])
    else:
        problem = invalid_input([("token", reason, code)], status=status)
    return problem.response(str(request.url.path))


@router.get(SIGN_IN, response_class=HTMLResponse, summary="the web page's sign-in form")
def sign_in_form() -> HTMLResponse:
    return _form()


@router.post(SIGN_IN, status_code=303, response_class=Response, summary=(
    "sign a browser in: the form field token (x-www-form-urlencoded); answers 303 to the page with a session cookie"),
    responses={303: {"description": "signed in: Set-Cookie rayduff_session (HttpOnly, SameSite=Strict), Location /"},
               **problem_responses(401, 403, 415, 422)},
    openapi_extra={"requestBody": {"required": True, "content": {FORM: {"schema": {
        "type": "object", "required": ["token"], "properties": {"token": {"type": "string", "minLength": 1}}}}}}})
async def sign_in(request: Request) -> Response:
    _same_origin(request)
    st = state(request)
    media = request.headers.get("content-type", "").split(";")[0].strip().lower()
    body = await request.body()
    if media != FORM and (media or body):  # an empty body is an empty form: its token is missing
        raise invalid_input([("body", f"must be {FORM} (a form with the field token), not {media or 'untyped'}")],
                            status=415)
    fields = parse_qs(body.decode("utf-8", "replace"), keep_blank_values=True)
    token = (fields.get("token") or [""])[0].strip()
    if not token:
        return _refuse(request, 422, "missing: type your token", "missing")
    if st.directory is None or not st.directory.enabled:
        return _refuse(request, 422, "this server has no users: it needs no sign-in")
    # a token not seen before costs a scrypt per user: in a thread, not in the event loop
    user = await asyncio.to_thread(st.directory.authenticate, token)
    if user is None:
        return _refuse(request, 401, "not a valid token")
    session = st.sessions.create(user.name)
    root = request.scope.get("root_path", "")  # under a reverse proxy's path prefix: its page
    response = Response(status_code=303, headers={"Location": root + "/", "Cache-Control": "no-store"})
    response.set_cookie(COOKIE, session, max_age=int(st.sessions.ttl_s), path=root + "/", httponly=True, samesite="strict",
                        secure=request.url.scheme == "https")
    return response


@router.post(SIGN_OUT, status_code=303, response_class=Response, summary="sign a browser out: its session ends, its cookie is cleared",
             responses={303: {"description": "signed out; Location /sign-in"}, **problem_responses(403)})
def sign_out(request: Request) -> Response:
    _same_origin(request)
    st = state(request)
    st.sessions.end(cookie_value(request.scope.get("headers") or []))
    root = request.scope.get("root_path", "")
    response = Response(status_code=303, headers={"Location": root + SIGN_IN, "Cache-Control": "no-store"})
    response.delete_cookie(COOKIE, path=root + "/", httponly=True, samesite="strict", secure=request.url.scheme == "https")
    return response
