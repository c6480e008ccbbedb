"""Must show 1 (issue 23): hostile input references, each refused with the one generic problem, and
no fetch made where the reference is refused before fetching.

Recorders (stdlib HTTP servers on 127.0.0.1 and 127.0.0.2, loopback only) note every request that
reaches them, and a spy on httpx's send notes every request attempted anywhere (10.x and
169.254.169.254 have no recorder here). Where a test needs the fetch to happen (a redirect, a drip,
a large body, a wrong type), the recorder's address is listed explicitly in the policy's networks,
as an operator would list a lab's own reference server. A name resolving to a given address is
made by a fake resolver in front of :func:`socket.getaddrinfo` (no DNS here).
"""

from __future__ import annotations

import http.server
import json
import socket
import tempfile
import time
from ipaddress import ip_network

import httpx
import pytest
from fastapi.testclient import TestClient

from conftest import NoCompute
from loopback_http import LoopbackHTTP
from service.app import create_app
from service.config import Settings
from service.input_references import OFF, REFUSED, ReferencePolicy, fetch_reference
from service.problems import Problem

pytestmark = pytest.mark.timeout(120)

AXES = {"F": {"values": [0.25, 0.75]}}
DRIP_SECONDS = 10.0  # how long the dripping server would go on (the deadline is 1 s)
BIG = 10 * 2**20


class Recorder(LoopbackHTTP):
    """A loopback HTTP server answering by path; ``seen`` lists (path, Host header) of each request."""

    def __init__(self, address: str = "127.0.0.1", redirect_to: str = ""):
        self.seen: list[tuple[str, str]] = []
        recorder = self

        class Handler(http.server.BaseHTTPRequestHandler):
            protocol_version = "HTTP/1.0"  # close-delimited bodies: /big needs no Content-Length

            def do_GET(self):  # noqa: N802
                recorder.seen.append((self.path, self.headers.get("Host", "")))
                route = {"/ok": self._ok, "/redirect": self._redirect, "/drip": self._drip, "/big": self._big,
                         "/big-declared": self._big_declared, "/text": self._text, "/status": self._status,
                         "/not-json": self._not_json, "/gzip": self._gzip}.get(self.path, self._status)
                try:
                    route()
                except (BrokenPipeError, ConnectionResetError):
                    pass  # the client gave up, as it should

            def _send(self, status: int, body: bytes, content_type: str = "application/json", **headers: str):
                self.send_response(status)
                self.send_header("Content-Type", content_type)
                for name, value in headers.items():
                    self.send_header(name.replace("_", "-"), value)
                self.end_headers()
                self.wfile.write(body)

            def _ok(self):
                self._send(200, json.dumps(AXES).encode())

            def _redirect(self):
                self._send(302, b"{}", Location=redirect_to)

            def _drip(self):
                self.send_response(200)
                self.send_header("Content-Type", "application/json")
                self.end_headers()
                self.wfile.write(b"[")
                end = time.monotonic() + DRIP_SECONDS
                while time.monotonic() < end:  # one byte a tenth of a second: no read ever waits long
                    self.wfile.write(b"0,")
                    self.wfile.flush()
                    time.sleep(0.1)
                self.wfile.write(b"0]")

            def _big(self):
                self.send_response(200)
                self.send_header("Content-Type", "application/json")
                self.end_headers()
                self.wfile.write(b"[" + b"0," * (BIG // 2) + b"0]")

            def _big_declared(self):
                body = b"[" + b"0," * (BIG // 2) + b"0]"
                self._send(200, body, Content_Length=str(len(body)))

            def _text(self):
                self._send(200, json.dumps(AXES).encode(), "text/html")

            def _status(self):
                self._send(500, json.dumps({"error": "internal detail 4711"}).encode())

            def _not_json(self):
                self._send(200, b"secret-payload 4711 {not json")

            def _gzip(self):
                self._send(200, b"\x1f\x8b", Content_Encoding="gzip")

            def log_message(self, *args):
                pass

        super().__init__(Handler, address)


@pytest.fixture
def aside():
    """A recorder on 127.0.0.2 (another loopback address), where a redirect points."""
    r = Recorder("127.0.0.2")
    yield r
    r.close()


@pytest.fixture
def refs(aside):
    r = Recorder("127.0.0.1", redirect_to=f"{aside.url}/ok")
    yield r
    r.close()


@pytest.fixture
def sent(monkeypatch):
    """Every request httpx was asked to send (by any client)."""
    calls: list[str] = []
    real = httpx.AsyncClient.send

    async def spy(self, request, **kw):
        calls.append(str(request.url))
        return await real(self, request, **kw)

    monkeypatch.setattr(httpx.AsyncClient, "send", spy)
    return calls


class Names:
    """``names[NAME] = [addresses]``: NAME resolves to those; :attr:`asked` counts lookups of each."""

    def __init__(self):
        self.table: dict[str, list[str]] = {}
        self.asked: dict[str, int] = {}

    def __setitem__(self, name: str, addresses: list[str]) -> None:
        self.table[name] = addresses


@pytest.fixture
def names(monkeypatch) -> Names:
    made = Names()
    real = socket.getaddrinfo

    def fake(host, port, *args, **kw):
        if host in made.table:
            made.asked[host] = made.asked.get(host, 0) + 1
            return [(socket.AF_INET6 if ":" in a else socket.AF_INET, socket.SOCK_STREAM, 6, "", (a, port))
                    for a in made.table[host]]
        return real(host, port, *args, **kw)

    monkeypatch.setattr(socket, "getaddrinfo", fake)
    return made


def policy(*hosts: str, networks: tuple[str, ...] = (), deadline_s: float = 5.0, max_bytes: int = 1_000_000):
    return ReferencePolicy(enabled=True, hosts=frozenset(hosts), networks=tuple(ip_network(n) for n in networks),
                           deadline_s=deadline_s, max_bytes=max_bytes)


def refused(href: str, pol: ReferencePolicy) -> dict:
    with pytest.raises(Problem) as caught:
        fetch_reference("axes", href, None, pol)
    return caught.value.body() | {"status": caught.value.status}


#: The one problem of every refused reference (as the route gives it for input ``axes``).
GENERIC = {"type": "urn:rayduff:problem:input-reference", "title": "Invalid input", "status": 422,
           "detail": f"inputs.axes.href: {REFUSED}", "field": "inputs.axes.href",
           "errors": [{"field": "inputs.axes.href", "message": REFUSED, "code": "not_allowed"}]}


def test_references_are_off_by_default(refs, sent):
    off = ReferencePolicy.from_settings(Settings.from_env({}))
    assert off.enabled is False
    body = refused(f"{refs.url}/ok", off)
    assert body["detail"] == f"inputs.axes.href: {OFF}" and body["errors"][0]["code"] == "not_allowed"
    assert refs.seen == [] and sent == []


def test_settings_turn_them_on():
    s = Settings.from_env({"RAYDUFF_INPUT_REFERENCES": "on", "RAYDUFF_REFERENCE_HOSTS": "Refs.Lab.Example., data.lab",
                           "RAYDUFF_REFERENCE_NETWORKS": "10.0.0.0/8,192.168.1.7", "RAYDUFF_REFERENCE_TIMEOUT": "3"})
    p = ReferencePolicy.from_settings(s)
    assert p.enabled and p.hosts == {"refs.lab.example", "data.lab"} and p.deadline_s == 3.0
    assert p.networks == (ip_network("10.0.0.0/8"), ip_network("192.168.1.7/32"))
    for env, line in (({"RAYDUFF_INPUT_REFERENCES": "yes"}, "input_references: must be on or off"),
                      ({"RAYDUFF_REFERENCE_NETWORKS": "10.0.0.0/33"},
                       "reference_networks: must be IP addresses or networks (CIDR), got '10.0.0.0/33'"),
                      ({"RAYDUFF_REFERENCE_HOSTS": "http://x"},
                       "reference_hosts: must be host names without scheme, port or path, got 'http://x'")):
        with pytest.raises(ValueError) as bad:
            Settings.from_env(env)
        assert str(bad.value) == line


@pytest.mark.parametrize("case", ["loopback IP", "localhost", "IPv6 loopback", "IPv4-mapped loopback",
                                  "metadata", "private", "name to metadata", "one bad address of two",
                                  "host not listed", "not http", "credentials", "unencodable name"])
def test_refused_before_any_fetch(case, refs, sent, names):
    port = refs.port
    names["metadata.lab.example"] = ["169.254.169.254"]
    names["mixed.lab.example"] = ["93.184.216.34", "127.0.0.1"]
    href, hosts = {
        "loopback IP": (f"http://127.0.0.1:{port}/ok", ["127.0.0.1"]),
        "localhost": (f"http://localhost:{port}/ok", ["localhost"]),  # the system's resolver: 127.0.0.1
        "IPv6 loopback": (f"http://[::1]:{port}/ok", ["::1"]),
        "IPv4-mapped loopback": (f"http://[::ffff:127.0.0.1]:{port}/ok", ["::ffff:127.0.0.1"]),
        "metadata": ("http://169.254.169.254/latest/meta-data/", ["169.254.169.254"]),
        "private": ("http://10.1.2.3/ok", ["10.1.2.3"]),
        "name to metadata": ("http://metadata.lab.example/latest/meta-data/", ["metadata.lab.example"]),
        "one bad address of two": (f"http://mixed.lab.example:{port}/ok", ["mixed.lab.example"]),
        "host not listed": (f"http://127.0.0.1:{port}/ok", ["refs.lab.example"]),
        "not http": (f"ftp://127.0.0.1:{port}/ok", ["127.0.0.1"]),
        "credentials": (f"http://user:pw@127.0.0.1:{port}/ok", ["127.0.0.1"]),
        "unencodable name": ("http://" + "a" * 70 + ".lab.example/ok", ["a" * 70 + ".lab.example"]),  # label > 63
    }[case]
    assert refused(href, policy(*hosts)) == GENERIC
    assert refs.seen == [] and sent == []


@pytest.mark.parametrize("path", ["/redirect", "/drip", "/big", "/big-declared", "/text", "/status", "/not-json",
                                  "/gzip"])
def test_refused_after_fetching(path, refs, aside):
    """The recorder is listed, so the fetch happens; what it answers is refused all the same, with
    the same problem, and nothing of it (status, content, size) is in the problem."""
    started = time.monotonic()
    body = refused(f"{refs.url}{path}", policy("127.0.0.1", networks=("127.0.0.1/32",), deadline_s=1.0))
    took = time.monotonic() - started
    assert body == GENERIC
    assert [p for p, _ in refs.seen] == [path]
    assert aside.seen == []  # the redirect's target (loopback, not listed) was never asked
    assert took < 1.0 + 0.8, took  # the drip: the total deadline (1 s), not a per-read one (each read is quick)
    assert "4711" not in json.dumps(body) and str(refs.port) not in json.dumps(body)


def test_the_redirect_target_would_have_answered(aside):
    assert httpx.get(f"{aside.url}/ok").json() == AXES  # so aside.seen == [] above means: not followed


def test_an_allowed_reference_is_fetched_from_the_checked_address(refs, names):
    pol = policy("127.0.0.1", "refs.lab.example", networks=("127.0.0.1/32",))
    assert fetch_reference("axes", f"{refs.url}/ok", "application/json", pol) == AXES
    # a name: resolved once, the connection made to the address checked, the name kept in Host
    names["refs.lab.example"] = ["127.0.0.1"]
    assert fetch_reference("axes", f"http://refs.lab.example:{refs.port}/ok", None, pol) == AXES
    assert refs.seen == [("/ok", f"127.0.0.1:{refs.port}"), ("/ok", f"refs.lab.example:{refs.port}")]
    assert names.asked == {"refs.lab.example": 1}


def test_a_size_cap_below_the_value_refuses_it(refs):
    small = policy("127.0.0.1", networks=("127.0.0.1/32",), max_bytes=len(json.dumps(AXES)) - 1)
    assert refused(f"{refs.url}/ok", small) == GENERIC


# ---------------------------------------------------------------------- through the API
def _client(data_dir: str, **settings) -> TestClient:
    made = Settings(data_dir=data_dir, **settings)
    return TestClient(create_app(made, executor=NoCompute(made)))


def test_the_api_refuses_with_a_problem_and_echoes_nothing_fetched(refs, sent):
    with tempfile.TemporaryDirectory() as d:
        off = _client(d).post("/processes/lyapunov/execution", json={"inputs": {"axes": {"href": f"{refs.url}/ok"}}})
        assert off.status_code == 422 and off.headers["content-type"].startswith("application/problem+json")
        assert off.json()["field"] == "inputs.axes.href" and off.json()["errors"][0]["message"] == OFF
        assert refs.seen == [] and sent == []
        on = _client(d, input_references="on", reference_hosts="127.0.0.1")
        r = on.post("/processes/lyapunov/execution", json={"inputs": {"axes": {"href": f"{refs.url}/ok"}}})
        assert r.status_code == 422 and r.json()["errors"] == GENERIC["errors"], r.text
        assert refs.seen == [] and sent == []
        # listed: fetched; a fetched value that is not valid is refused at the reference, without its content
        listed = _client(d, input_references="on", reference_hosts="127.0.0.1", reference_networks="127.0.0.1")
        r = listed.post("/processes/lyapunov/execution",
                        json={"inputs": {"axes": AXES, "params": {"href": f"{refs.url}/ok"}}})
        assert r.status_code == 422 and r.json()["field"] == "inputs.params.href", r.text
        inline = listed.post("/processes/lyapunov/execution", json={"inputs": {"axes": AXES, "params": AXES}})
        assert inline.json()["field"] == "inputs.params.F"  # in-line, the member is named (the client wrote it)
        assert r.json()["errors"][0]["code"] == inline.json()["errors"][0]["code"]  # by reference: its code only
        assert "values" not in r.text and '"F"' not in r.text and "'F'" not in r.text
        r = listed.post("/processes/lyapunov/execution", json={"inputs": {"axes": {"href": f"{refs.url}/ok"}}})
        assert r.status_code == 201, r.text
        assert [p for p, _ in refs.seen] == ["/ok", "/ok"]
