"""``GET /``: the OGC API landing page as JSON, or the web page for a browser (content negotiation).

OGC API - Processes 1.0 /req/core/landingpage-success: links to the API definition
(``service-desc``, ``service-doc``), ``/conformance`` and ``/processes``; /rec/job-list/job-list-landing-page
adds ``/jobs``. The representation is chosen by ``?f=json|html`` if given, else by the
``Accept`` header (RFC 9110 12.5.1: the media type of highest quality; a tie, ``*/*`` or no
header gives JSON, the API's own format). Browsers ask for ``text/html`` first and get the web
page of :mod:`service.web` (when it is installed); the JSON links to it as ``alternate``.
"""

from __future__ import annotations

from typing import Annotated, Literal, Optional

from fastapi import APIRouter, Query, Request
from fastapi.responses import JSONResponse

from service.problems import Problem
from service.schemas import LandingPage, Link, problem_responses

from .common import href

try:  # the web page's handler (service.web.index) is another module's; the API works without it
    from service.web import index as web_page
except ImportError:
    web_page = None

__all__ = ["router", "landing_page", "negotiate"]

router = APIRouter(tags=["landing page"])

OGC_REL = "http://www.opengis.net/def/rel/ogc/1.0/"
JSON, HTML = "application/json", "text/html"
TITLE = "rayduff"
DESCRIPTION = ("Distributed parameter scans of the modified Rayleigh-Duffing oscillator, an OGC API - Processes "
               "(Part 1: Core 1.0) server: every scan kind is a process; a job's result is a zarr store")


def landing_page(request: Request, *, html: bool) -> LandingPage:
    links = [
        Link(href=href(request, "?f=json"), rel="self", type=JSON, title="this document"),
        Link(href=href(request, "openapi.json"), rel="service-desc", type="application/vnd.oai.openapi+json;version=3.0",
             title="the API definition (OpenAPI 3)"),
        Link(href=href(request, "docs"), rel="service-doc", type=HTML, title="the API documentation"),
        Link(href=href(request, "conformance"), rel=OGC_REL + "conformance", type=JSON,
             title="OGC conformance classes this server implements"),
        Link(href=href(request, "processes"), rel=OGC_REL + "processes", type=JSON, title="the scan kinds (processes)"),
        Link(href=href(request, "jobs"), rel=OGC_REL + "job-list", type=JSON, title="the jobs"),
        Link(href=href(request, "model"), rel="describedby", type=JSON, title="the oscillator: equation and parameters"),
    ]
    if html:
        links.insert(1, Link(href=href(request, "?f=html"), rel="alternate", type=HTML, title="the web page"))
    return LandingPage(title=TITLE, description=DESCRIPTION, links=links)


def _quality(accept: str, media_type: str) -> float:
    """The quality ``accept`` gives ``media_type``: that of its most specific matching range."""
    main = media_type.split("/")[0]
    best, specificity = 0.0, -1
    for item in accept.split(","):
        parts = [p.strip() for p in item.split(";")]
        rng = parts[0].lower()
        q = 1.0
        for param in parts[1:]:
            name, _, value = param.partition("=")
            if name.strip().lower() == "q":
                try:
                    q = max(0.0, min(1.0, float(value)))
                except ValueError:
                    q = 0.0
        level = 2 if rng == media_type else 1 if rng == f"{main}/*" else 0 if rng == "*/*" else -1
        if level > specificity:
            best, specificity = q, level
    return best if specificity >= 0 else 0.0


def negotiate(accept: str | None) -> str | None:
    """``"json"`` or ``"html"`` for an ``Accept`` header, None if it accepts neither."""
    if not accept or not accept.strip():
        return "json"
    q_json, q_html = _quality(accept, JSON), _quality(accept, HTML)
    if q_html > q_json:
        return "html"
    return "json" if q_json > 0 else None


@router.get("/", response_model=LandingPage, response_model_exclude_none=True,
            summary="landing page: links to the API definition, conformance, processes and jobs (JSON), or the web page",
            responses={200: {"description": "the landing page (JSON), or the web page (HTML) for a browser",
                             "content": {HTML: {"schema": {"type": "string"}}}},
                       **problem_responses(406, 422)})
def landing(
    request: Request,
    f: Annotated[Optional[Literal["json", "html"]], Query(description=(
        "the representation: json (the landing page) or html (the web page); default: by the Accept header"))] = None,
):
    page = web_page
    chosen = f or negotiate(request.headers.get("accept"))
    if chosen == "html" and page is not None:
        html = page()
        html.headers["Vary"] = "Accept"
        return html
    if chosen is None or chosen == "html":
        raise Problem(406, "this page is application/json" + (" or text/html" if page is not None else "")
                      + f"; the request accepts neither (Accept: {request.headers.get('accept')})", type="not-acceptable",
                      headers={"Vary": "Accept"})
    body = landing_page(request, html=page is not None).model_dump(exclude_none=True)
    return JSONResponse(body, headers={"Vary": "Accept"})
