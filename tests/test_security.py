"""Hostile input and access: bearer-token auth (everything but /health), loopback by default
and said so at startup, unguessable job ids, and the body limit for bodies without a
Content-Length. (Field-level validation, non-finite numbers, points/result/queued-jobs
limits and zarr path traversal are in tests/test_service_validation.py.)"""

from __future__ import annotations

import json
import secrets
import socket
import time
import warnings

import httpx
import pytest
import xarray as xr

from conftest import NoCompute, wait_job

pytestmark = pytest.mark.timeout(240)

SMALL = {"axes": {"F": {"values": [0.5, 1.0]}}, "options": {"transient_periods": 1, "periods": 3, "warmup_periods": 0}}
PROBLEM = "application/problem+json"


def assert_401(r: httpx.Response) -> dict:
    assert r.status_code == 401, (r.request.method, r.request.url, r.status_code, r.text[:300])
    assert r.headers["content-type"].startswith(PROBLEM)
    assert r.headers["www-authenticate"].startswith("Bearer")
    body = r.json()
    assert body["status"] == 401 and body["title"] == "Unauthorized" and "token" in body["detail"]
    return body


def test_token_protects_everything_but_health(server_factory):
    token = secrets.token_urlsafe(24)
    server = server_factory(args=["--token", token], workers=1)
    url = server.url
    good = {"Authorization": f"Bearer {token}"}

    # /health answers without a token (orchestrators' health checks)
    assert httpx.get(f"{url}/health").status_code == 200
    assert httpx.head(f"{url}/health").status_code in (200, 405)  # not refused for want of a token

    # a job submitted with the token
    r = httpx.post(f"{url}/processes/lyapunov/execution", json={"inputs": SMALL}, headers=good)
    assert r.status_code == 201, r.text
    job_id = r.json()["jobID"]
    info = {}
    for _ in range(600):  # at most 120 s
        info = httpx.get(f"{url}/jobs/{job_id}", headers=good).json()
        if info["status"] in ("successful", "failed", "dismissed"):
            break
        time.sleep(0.2)
    assert info["status"] == "successful", info

    requests = [("GET", "/"), ("GET", "/openapi.json"), ("GET", "/docs"), ("GET", "/conformance"),
                ("GET", "/processes"), ("GET", "/processes/lyapunov"), ("GET", "/jobs"), ("GET", f"/jobs/{job_id}"),
                ("GET", f"/jobs/{job_id}/results"), ("GET", f"/jobs/{job_id}/zarr"), ("HEAD", f"/jobs/{job_id}/zarr"),
                ("GET", f"/jobs/{job_id}/zarr/lle/c/0"), ("GET", f"/jobs/{job_id}/result.nc"),
                ("GET", f"/jobs/{job_id}/plot.png"), ("DELETE", f"/jobs/{job_id}"), ("GET", "/no/such/route"),
                ("POST", "/health"), ("GET", "/health/../jobs")]
    for method, path in requests:
        # no token, a wrong one, another scheme, a prefix of the right one
        for headers in ({}, {"Authorization": "Bearer wrong-token-value"}, {"Authorization": f"Basic {token}"},
                        {"Authorization": f"Bearer {token[:-1]}"}, {"Authorization": f"bearer{token}"}):
            r = httpx.request(method, url + path, headers=headers)
            if method == "HEAD":
                assert r.status_code == 401 and r.headers["www-authenticate"].startswith("Bearer"), (path, r.status_code)
            else:
                assert_401(r)
    r = httpx.post(f"{url}/processes/lyapunov/execution", json={"inputs": SMALL})
    assert_401(r)
    assert httpx.get(f"{url}/jobs", headers=good).json()["numberMatched"] == 1  # nothing was created without it

    # with the token everything works, the zarr store included
    doc = httpx.get(f"{url}/openapi.json", headers=good)
    assert doc.status_code == 200
    # the document says so: bearer everywhere, none on /health
    doc = doc.json()
    assert doc["components"]["securitySchemes"]["bearer"] == {**doc["components"]["securitySchemes"]["bearer"],
                                                              "type": "http", "scheme": "bearer"}
    assert doc["security"] == [{"bearer": []}] and doc["paths"]["/health"]["get"]["security"] == []
    assert httpx.get(f"{url}/jobs/{job_id}/zarr/zarr.json", headers=good).status_code == 200
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ds = xr.open_zarr(f"{url}/jobs/{job_id}/zarr", storage_options={"headers": good}).load()
    assert ds["lle"].shape == (2,)
    assert httpx.delete(f"{url}/jobs/{job_id}", headers=good).json()["status"] == "dismissed"

    log = server.log_text()
    assert "bearer-token authentication on" in log
    assert token not in log  # never logged


def test_browser_signs_in_by_a_form_with_a_session_cookie(server_factory):
    """The web page (which cannot send a header) loads once POST /sign-in set a session cookie:
    an opaque id, not the token; the old GET /?token=... signs nobody in."""
    token = secrets.token_urlsafe(24)
    server = server_factory(args=["--token", token], workers=1)
    url = server.url
    assert httpx.get(f"{url}/").status_code == 401
    page_load = httpx.get(f"{url}/", headers={"Accept": "text/html"}, follow_redirects=False)
    assert page_load.status_code == 303 and page_load.headers["location"] == "/sign-in"
    form = httpx.get(f"{url}/sign-in")
    assert form.status_code == 200 and 'method="post"' in form.text and 'name="token"' in form.text
    wrong = httpx.post(f"{url}/sign-in", data={"token": "not-the-token"})
    assert wrong.status_code == 401 and wrong.json()["field"] == "token" and "set-cookie" not in wrong.headers
    assert httpx.post(f"{url}/sign-in", data={}).json()["field"] == "token"
    old = httpx.get(f"{url}/", params={"token": token}, follow_redirects=False)
    assert old.status_code == 401 and "set-cookie" not in old.headers
    signin = httpx.post(f"{url}/sign-in", data={"token": token}, follow_redirects=False)
    assert signin.status_code == 303 and signin.headers["location"] == "/"
    cookie = signin.headers["set-cookie"]
    session = signin.cookies["rayduff_session"]
    assert token not in cookie and len(session) == 43
    attrs = {part.strip().split("=")[0].lower(): part.strip() for part in cookie.split(";")[1:]}
    assert "httponly" in attrs and attrs["samesite"].lower() == "samesite=strict" and "secure" not in attrs  # http here
    assert attrs["max-age"] == f"Max-Age={8 * 3600}"
    with httpx.Client(base_url=url, cookies={"rayduff_session": session}) as browser:
        page = browser.get("/", headers={"Accept": "text/html"})  # a browser's page load (others get JSON there)
        assert page.status_code == 200 and "<html" in page.text.lower()
        assert browser.get("/ui/app.js").status_code == 200
        assert browser.get("/jobs").status_code == 200
        out = browser.post("/sign-out", follow_redirects=False)
        assert out.status_code == 303 and out.headers["location"] == "/sign-in"
        assert "Max-Age=0" in out.headers["set-cookie"]
    # the session is over on the server too, not only in the browser
    assert httpx.get(f"{url}/jobs", cookies={"rayduff_session": session}).status_code == 401
    # a forged session is none; the raw token as a cookie is none either
    assert httpx.get(f"{url}/jobs", cookies={"rayduff_session": session[:-1] + "x"}).status_code == 401
    assert httpx.get(f"{url}/jobs", cookies={"rayduff_session": token}).status_code == 401
    assert httpx.get(f"{url}/jobs", params={"token": token}).status_code == 401
    # another site's page cannot sign a browser in
    assert httpx.post(f"{url}/sign-in", data={"token": token}, headers={"Origin": "https://elsewhere.example"}
                      ).status_code == 403
    assert token not in server.log_text()


def test_token_from_environment(server_factory):
    token = secrets.token_hex(16)
    server = server_factory(env={"RAYDUFF_TOKEN": token}, workers=1)
    assert_401(httpx.get(f"{server.url}/jobs"))
    assert httpx.get(f"{server.url}/jobs", headers={"Authorization": f"Bearer {token}"}).status_code == 200
    assert httpx.get(f"{server.url}/health").status_code == 200


def test_token_setting_is_validated_and_not_in_repr():
    from service.config import Settings

    s = Settings.from_env({"RAYDUFF_TOKEN": "s3cr3t-value"})
    assert s.token.get_secret_value() == "s3cr3t-value"
    assert "s3cr3t" not in repr(s) and "s3cr3t" not in str(s) and "s3cr3t" not in repr(s.model_dump())
    assert Settings.from_env({}, token="flag-wins-here").token.get_secret_value() == "flag-wins-here"
    for bad in ("short", "has a space in it"):
        with pytest.raises(ValueError, match="token") as refused:
            Settings.from_env({"RAYDUFF_TOKEN": bad})
        # the refusal names the setting, never the value (nor does pydantic's error behind it)
        assert bad not in str(refused.value) and bad not in str(refused.value.__context__)


def test_no_token_binds_loopback_and_says_so(live_server, live_server_process):
    from service.config import Settings

    assert Settings.from_env({}).host == "127.0.0.1"
    assert "no token set: binding loopback (127.0.0.1) only" in live_server_process.log_text()
    assert httpx.get(f"{live_server}/jobs").status_code == 200  # no token needed then
    # the port is not open on any other address of this machine
    try:
        addresses = {a[4][0] for a in socket.getaddrinfo(socket.gethostname(), None, socket.AF_INET)}
    except socket.gaierror:
        addresses = set()
    for addr in addresses - {"127.0.0.1"}:
        if addr.startswith("127."):
            continue
        with socket.socket() as s:
            s.settimeout(2)
            assert s.connect_ex((addr, live_server_process.port)) != 0, addr


def test_job_ids_are_unguessable(live_server, monkeypatch):
    # 128 bits from the secrets module: 32 lowercase hex digits, all different
    ids = []
    for _ in range(5):
        r = httpx.post(f"{live_server}/processes/lyapunov/execution", json={"inputs": SMALL})
        assert r.status_code == 201, r.text
        ids.append(r.json()["jobID"])
    assert len(set(ids)) == len(ids)
    assert all(len(i) == 32 and int(i, 16) >= 0 and i == i.lower() for i in ids)
    for i in ids:
        wait_job(live_server, i)
    # and they come from secrets.token_hex(16) (not a counter, not random.random)
    import service.routes.processes as processes

    calls = []
    real = processes.secrets.token_hex

    def spy(n=None):
        calls.append(n)
        return real(n)

    monkeypatch.setattr(processes.secrets, "token_hex", spy)
    from fastapi.testclient import TestClient

    from service.app import create_app
    from service.config import Settings

    import tempfile

    with tempfile.TemporaryDirectory() as d:
        app = create_app(Settings(data_dir=d), executor=NoCompute())
        client = TestClient(app)  # no lifespan: no cluster
        r = client.post("/processes/lyapunov/execution", json={"inputs": SMALL})
        assert r.status_code == 201, r.text
        assert calls == [16] and len(r.json()["jobID"]) == 32


def test_chunked_body_over_limit_is_413(live_server):
    # no Content-Length (chunked transfer): the limit still holds, counted as the body arrives
    piece = json.dumps({"inputs": {"axes": {"F": {"values": [0.5] * 50_000}}}}).encode()

    def body():
        for _ in range(10):
            yield piece

    r = httpx.post(f"{live_server}/processes/lyapunov/execution", content=body(),
                   headers={"content-type": "application/json"}, timeout=60)
    assert r.status_code == 413, r.text[:300]
    assert r.headers["content-type"].startswith(PROBLEM) and r.json()["field"] == "body"


@pytest.mark.parametrize("body, field", [
    ({"inputs": SMALL, "mode": "sync"}, "mode"),
    ({"inputs": {**SMALL, "options": {**SMALL["options"], "periods": 1e400}}}, "inputs.options.periods"),
    ({"inputs": SMALL, "response": "inline"}, "response"),  # raw and document are the standard's values
])
def test_strict_top_level(live_server, body, field):
    raw = json.dumps(body).replace("Infinity", "1e400")
    r = httpx.post(f"{live_server}/processes/lyapunov/execution", content=raw, headers={"content-type": "application/json"})
    assert r.status_code == 422, r.text
    assert r.json()["field"] == field, r.json()
