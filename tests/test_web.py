"""The web page's router with the landing page that serves it to browsers (no server, no kernels run)."""

from __future__ import annotations

from fastapi import FastAPI
from fastapi.testclient import TestClient

from rayduff_kernels.model import FIELD_NAMES
from service.routes.landing import router as landing_router
from service.routes.model import router as model_router
from service.web import router


def _client():
    app = FastAPI()
    app.include_router(landing_router)
    app.include_router(model_router)
    app.include_router(router)
    return TestClient(app)


def test_index_and_assets():
    c = _client()
    # a browser's Accept header: the web page (everyone else gets the JSON landing page, tests/test_ogc_core.py)
    r = c.get("/", headers={"Accept": "text/html,application/xhtml+xml,application/xml;q=0.9,*/*;q=0.8"})
    assert r.status_code == 200 and r.headers["content-type"].startswith("text/html")
    for needle in ('id="jobs"', 'id="kind-tabs"', 'id="job-plot"', 'id="job-snippet"', "/ui/app.js"):
        assert needle in r.text
    js = c.get("/ui/app.js")
    assert js.status_code == 200 and "javascript" in js.headers["content-type"]
    assert "/processes" in js.text and "plot.png" in js.text and "xr.open_zarr" in js.text
    assert c.get("/ui/style.css").status_code == 200
    assert c.get("/ui/index.html").status_code == 404
    assert c.get("/ui/..%2Fweb.py").status_code == 404


def test_model_json_is_the_model():
    m = _client().get("/model").json()
    names = [p["name"] for p in m["parameters"] + m["initial_conditions"]]
    assert tuple(names) == FIELD_NAMES
    assert all(p["description"] for p in m["parameters"])
