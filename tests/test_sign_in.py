"""The web sign-in's parts without a server: sessions (opaque ids kept hashed, expiry, sign-out)
and the form's answers through the app in-process (redirects, cookie attributes, refusals)."""

from __future__ import annotations

import hashlib
import warnings

import pytest

with warnings.catch_warnings():  # starlette's TestClient on httpx: deprecated there, still what FastAPI ships
    warnings.simplefilter("ignore")
    from fastapi.testclient import TestClient

from service.app import create_app
from service.config import Settings
from service.sessions import Sessions

TOKEN = "a-token-of-this-test"


class NoCompute:  # the routes only read the ledger here: no cluster
    ready = type("E", (), {"is_set": staticmethod(lambda: True)})()

    def enqueue(self, job_id): pass
    def cancel(self, job_id): pass
    def workers(self): return {}
    def scheduler_address(self): return None


@pytest.fixture
def client(tmp_path):
    app = create_app(Settings(data_dir=str(tmp_path), token=TOKEN, session_ttl=600), executor=NoCompute())
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        yield TestClient(app, follow_redirects=False)


def test_a_session_is_kept_by_its_hash_and_expires():
    now = [1000.0]
    sessions = Sessions(60, clock=lambda: now[0])
    sid = sessions.create("alice")
    assert len(sid) == 43 and sessions.user(sid) == "alice"
    assert sid.encode() not in repr(sessions._by_hash).encode()
    assert list(sessions._by_hash) == [hashlib.sha256(sid.encode()).digest()]
    now[0] += 59.9
    assert sessions.user(sid) == "alice"
    now[0] += 0.2  # past its 60 s
    assert sessions.user(sid) is None and len(sessions) == 0
    other = sessions.create("bob")
    sessions.end(other)
    assert sessions.user(other) is None and sessions.user("") is None


def test_the_form_signs_in_and_out(client):
    page = client.get("/", headers={"Accept": "text/html"})
    assert page.status_code == 303 and page.headers["location"] == "/sign-in"
    r = client.post("/sign-in", data={"token": TOKEN})
    assert r.status_code == 303 and r.headers["location"] == "/"
    cookie = r.headers["set-cookie"]
    assert "HttpOnly" in cookie and "samesite=strict" in cookie.lower() and "Max-Age=600" in cookie
    assert TOKEN not in cookie and "Secure" not in cookie
    assert client.get("/jobs").status_code == 200
    assert client.post("/sign-out").headers["location"] == "/sign-in"
    assert client.get("/jobs").status_code == 401


def test_the_form_under_a_reverse_proxys_prefix(tmp_path):
    """Behind a proxy under ``/rayduff`` (uvicorn's ``--root-path``: every path carries the prefix):
    the open paths stay open, the redirects, the form's action and the cookie's Path are the
    prefix's, and the page's own origin is not "another site"."""
    app = create_app(Settings(data_dir=str(tmp_path), token=TOKEN), executor=NoCompute())
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        client = TestClient(app, root_path="/rayduff", follow_redirects=False)
    health = client.get("/rayduff/health")  # an orchestrator's check needs no token
    assert health.status_code in (200, 503) and health.json()["sign_in"] is True
    assert client.get("/rayduff/jobs").status_code == 401
    page = client.get("/rayduff/", headers={"Accept": "text/html"})
    assert page.status_code == 303 and page.headers["location"] == "/rayduff/sign-in"
    form = client.get("/rayduff/sign-in")
    assert form.status_code == 200 and 'action="sign-in"' in form.text  # relative: /rayduff/sign-in
    origin = {"Origin": "http://testserver"}  # the page's origin: no path, whatever the prefix
    r = client.post("/rayduff/sign-in", data={"token": TOKEN}, headers=origin)
    assert r.status_code == 303 and r.headers["location"] == "/rayduff/"
    assert "Path=/rayduff/" in r.headers["set-cookie"]
    assert client.get("/rayduff/jobs").status_code == 200
    out = client.post("/rayduff/sign-out", headers=origin)
    assert out.status_code == 303 and out.headers["location"] == "/rayduff/sign-in"
    assert "Path=/rayduff/" in out.headers["set-cookie"]
    assert client.get("/rayduff/jobs").status_code == 401


def test_health_says_whether_a_browser_signs_in(client, tmp_path):
    """The web page asks /health (open to all) whether to offer signing out, not a protected route
    (whose 401 would be an error in the browser's console on every load)."""
    assert client.get("/health").json()["sign_in"] is True
    open_app = create_app(Settings(data_dir=str(tmp_path / "open")), executor=NoCompute())
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        assert TestClient(open_app).get("/health").json()["sign_in"] is False


def test_secure_under_https(tmp_path):
    app = create_app(Settings(data_dir=str(tmp_path), token=TOKEN), executor=NoCompute())
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        https = TestClient(app, base_url="https://lab.example", follow_redirects=False)
        assert "Secure" in https.post("/sign-in", data={"token": TOKEN}).headers["set-cookie"]


@pytest.mark.parametrize("data, headers, status, field", [
    ({"token": "wrong"}, {}, 401, "token"),
    ({}, {}, 422, "token"),
    ({"token": "  "}, {}, 422, "token"),
    (None, {"content-type": "application/json"}, 415, "body"),
    ({"token": TOKEN}, {"Origin": "https://elsewhere.example"}, 403, "Origin"),
])
def test_a_refused_sign_in_names_its_field(client, data, headers, status, field):
    r = client.post("/sign-in", data=data, headers=headers) if data is not None else \
        client.post("/sign-in", content=b'{"token": "x"}', headers=headers)
    assert r.status_code == status and r.headers["content-type"].startswith("application/problem+json")
    assert r.json()["field"] == field and "set-cookie" not in r.headers


def test_a_browser_gets_the_form_again_with_the_reason(client):
    r = client.post("/sign-in", data={"token": "wrong"}, headers={"Accept": "text/html"})
    assert r.status_code == 401 and r.headers["content-type"].startswith("text/html")
    assert "not a valid token" in r.text and 'name="token"' in r.text and "wrong" not in r.text


def test_a_token_typed_into_a_url_is_blanked_in_the_access_log():
    import logging

    from service.log_redaction import RedactCredentials

    record = logging.LogRecord("uvicorn.access", logging.INFO, __file__, 1, '%s - "%s %s HTTP/%s" %d', (
        "127.0.0.1:1", "GET", "/?f=html&token=s3cret-value&x=1", "1.1", 401), None)
    RedactCredentials().filter(record)
    assert record.getMessage() == '127.0.0.1:1 - "GET /?f=html&token=REDACTED&x=1 HTTP/1.1" 401'
