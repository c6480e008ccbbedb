"""Must show 5 (issue 23, the API and xarray part): the service behind a real reverse proxy, Debian's
nginx on loopback, under the path prefix ``/rayduff`` (``--root-path /rayduff``): the landing
page's links, a job's ``Location`` and links, its results, ``xr.open_zarr`` of its store, and the
web page's asset URLs all work through the proxy; a proxy that terminates TLS
(``X-Forwarded-Proto: https``, believed from a trusted proxy: loopback, uvicorn's proxy headers)
gets https links; a request for a host the service does not answer to (``--trusted-hosts``) is
refused with a 400 problem.

The proxy (two nginx servers, ``plain`` and ``tls``) is tests/reverse_proxy.py's, shared with the
web page's browser test through it (tests/test_reverse_proxy_browser.py). Skipped where nginx is
not installed (``apt-get install -y nginx``).
"""

from __future__ import annotations

import re
import warnings
from urllib.parse import urljoin

import httpx
import pytest
import xarray as xr

from conftest import wait_job
from reverse_proxy import PREFIX, proxied  # noqa: F401  (proxied: the fixture)

pytestmark = [pytest.mark.timeout(400)]

INPUTS = {"axes": {"F": {"values": [0.25, 0.5, 0.75]}},
          "options": {"duration": "fixed", "transient_periods": 5, "periods": 10, "warmup_periods": 0}}


def _links(doc) -> list[str]:
    """Every ``href`` of a document, at any depth."""
    if isinstance(doc, dict):
        return ([doc["href"]] if isinstance(doc.get("href"), str) else []) + [h for v in doc.values() for h in _links(v)]
    if isinstance(doc, list):
        return [h for v in doc for h in _links(v)]
    return []


def test_everything_works_through_the_proxy_under_a_prefix(proxied):
    server, nginx = proxied()
    base = f"http://127.0.0.1:{nginx.plain}{PREFIX}"

    # the landing page: every link under the prefix, each answering through the proxy
    landing = httpx.get(f"{base}/", headers={"Accept": "application/json"})
    assert landing.status_code == 200, landing.text
    hrefs = _links(landing.json())
    assert hrefs and all(h.startswith(base + "/") for h in hrefs), hrefs
    for h in hrefs:
        assert httpx.get(h, timeout=60).status_code == 200, h

    # a job: Location and every link under the prefix; its results and its store through the proxy
    r = httpx.post(f"{base}/processes/lyapunov/execution", json={"inputs": INPUTS}, timeout=60)
    assert r.status_code == 201, r.text
    job_id = r.json()["jobID"]
    assert r.headers["location"] == f"{base}/jobs/{job_id}"
    info = wait_job(base, job_id, timeout=300)
    assert info["status"] == "successful", info
    status_links = _links(info)
    results = httpx.get(f"{base}/jobs/{job_id}/results").json()
    assert all(h.startswith(base + "/") for h in status_links + _links(results)), (status_links, results)
    for h in set(status_links + _links(results)):
        assert httpx.get(h, timeout=120).status_code in (200, 501), h  # 501: plots not installed
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        through = xr.open_zarr(f"{base}/jobs/{job_id}/zarr").load()
        on_disk = xr.open_zarr(server.data_dir / "jobs" / job_id / "result.zarr").load()
    xr.testing.assert_identical(through, on_disk)
    assert through.sizes["F"] == 3

    # the web page: its stylesheet and script resolve under the prefix and load through the proxy
    page = httpx.get(f"{base}/", headers={"Accept": "text/html"})
    assert page.status_code == 200 and page.headers["content-type"].startswith("text/html")
    assets = [a for a in re.findall(r'<(?:link[^>]*href|script[^>]*src)="([^"#]+)"', page.text)
              if not a.startswith("data:")]
    assert any(a.endswith(".css") for a in assets) and sum(a.endswith(".js") for a in assets) >= 2, assets
    for asset in assets:
        absolute = urljoin(f"{base}/", asset)
        assert absolute.startswith(f"{base}/ui/"), absolute
        got = httpx.get(absolute)
        assert got.status_code == 200 and ("css" in got.headers["content-type"] or "javascript" in got.headers["content-type"])
    script = urljoin(f"{base}/", next(a for a in assets if a.endswith("api.js")))
    # the script's API root, as api.js takes it (new URL("..", its own src)), is the prefix
    assert "new URL(\"..\", document.currentScript.src)" in httpx.get(script).text
    assert urljoin(script, "..") == f"{base}/"

    # a proxy that terminated TLS: https links under the prefix
    tls = f"http://127.0.0.1:{nginx.tls}{PREFIX}"
    doc = httpx.get(f"{tls}/jobs/{job_id}").json()
    assert doc["jobID"] == job_id
    assert _links(doc) and all(h.startswith(f"https://127.0.0.1:{nginx.tls}{PREFIX}/") for h in _links(doc)), doc

    # trusted hosts: another Host is refused, by the proxy's upstream and directly
    for url in (f"{base}/jobs/{job_id}", f"{server.url}/jobs/{job_id}"):
        refused = httpx.get(url, headers={"Host": "attacker.example"})
        assert refused.status_code == 400 and refused.headers["content-type"].startswith("application/problem+json")
        assert refused.json()["field"] == "Host"
    assert httpx.get(f"http://localhost:{nginx.plain}{PREFIX}/jobs/{job_id}").status_code == 200
