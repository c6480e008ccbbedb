"""The web page: jobs with live status, a form per kind, a job page with its plot.

Plain HTML, CSS and a little JavaScript from :mod:`service.static`, no build step. Everything the
page shows comes from the public API (``/model`` for the equation and the parameters' symbols,
``/processes``, ``/jobs``, ``/jobs/{id}``, ``/jobs/{id}/results``, ``/jobs/{id}/plot.png``); this
router serves only the page's static files.

The page is served at ``GET /`` to browsers (``Accept: text/html``, or ``/?f=html``) by the
landing page's content negotiation (:mod:`service.routes.landing`, which calls :func:`index`);
everyone else gets the JSON landing page there. The app includes the page's assets with
``app.include_router(service.web.router)``.
"""

from __future__ import annotations

from pathlib import Path

from fastapi import APIRouter, HTTPException
from fastapi.responses import FileResponse, HTMLResponse

__all__ = ["router", "STATIC", "index"]

STATIC = Path(__file__).resolve().parent / "static"
_JS = "text/javascript; charset=utf-8"
#: The page's files: its scripts, one concept each, loaded in this order by index.html.
_FILES = {
    "api.js": _JS,
    "colormaps.js": _JS,
    "plot.js": _JS,
    "map2d.js": _JS,
    "plot1d.js": _JS,
    "explorer.js": _JS,
    "app.js": _JS,
    "sign-in.js": _JS,  # the sign-out button (issue 23)
    "style.css": "text/css; charset=utf-8",
}

router = APIRouter(tags=["web page"])


def index() -> HTMLResponse:
    """The web page (for ``GET /`` when HTML is asked for)."""
    return HTMLResponse((STATIC / "index.html").read_text(encoding="utf-8"), headers={"Cache-Control": "no-cache"})


@router.get("/ui/{name}", include_in_schema=False)
def static_file(name: str) -> FileResponse:
    media = _FILES.get(name)
    if media is None:
        raise HTTPException(status_code=404, detail=f"no such file: {name}")
    return FileResponse(STATIC / name, media_type=media, headers={"Cache-Control": "no-cache"})
