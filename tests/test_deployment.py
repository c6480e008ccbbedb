"""The deployment settings in-process (issue 23): ``root_path`` in links and ``Location``, ``trusted_hosts`` refusing another ``Host`` with a 400
problem, and the settings' own checks. Behind a real proxy: tests/test_reverse_proxy_live.py."""

from __future__ import annotations

import pytest
from fastapi.testclient import TestClient

from conftest import NoCompute
from rayduff.cli import build_parser
from service.app import create_app
from service.config import Settings, SettingsError

pytestmark = pytest.mark.timeout(120)

INPUTS = {"axes": {"F": {"values": [0.5]}}, "options": {"periods": 10, "transient_periods": 5}}


def _client(tmp_path, **settings) -> TestClient:
    """The app as ``rayduff serve`` runs it: its root_path the ASGI server's (uvicorn's; here the TestClient's)."""
    made = Settings(data_dir=str(tmp_path), **settings)
    return TestClient(create_app(made, executor=NoCompute(made)), root_path=made.root_path)


def test_links_and_location_carry_the_root_path(tmp_path):
    c = _client(tmp_path, root_path="/lab/rayduff/")  # a trailing slash is dropped
    # the ASGI server puts the prefix the proxy stripped back in front of the path (uvicorn: root_path + path)
    r = c.post("/lab/rayduff/processes/lyapunov/execution", json={"inputs": INPUTS})
    assert r.status_code == 201, r.text
    job_id = r.json()["jobID"]
    assert r.headers["location"] == f"http://testserver/lab/rayduff/jobs/{job_id}"
    assert {link["href"] for link in r.json()["links"]} >= {f"http://testserver/lab/rayduff/jobs/{job_id}",
                                                           "http://testserver/lab/rayduff/processes/lyapunov"}
    assert c.get(f"/lab/rayduff/jobs/{job_id}").json()["jobID"] == job_id
    landing = c.get("/lab/rayduff/", headers={"Accept": "application/json"}).json()
    assert landing["links"] and all(link["href"].startswith("http://testserver/lab/rayduff/") for link in landing["links"])


def test_without_a_root_path_nothing_changes(tmp_path):
    r = _client(tmp_path).post("/processes/lyapunov/execution", json={"inputs": INPUTS})
    assert r.headers["location"] == f"http://testserver/jobs/{r.json()['jobID']}"


def test_trusted_hosts_refuse_another_host_with_a_problem(tmp_path):
    c = _client(tmp_path, trusted_hosts="testserver,*.lab.example")
    assert c.get("/conformance").status_code == 200
    assert c.get("/conformance", headers={"Host": "api.lab.example:8443"}).status_code == 200
    r = c.get("/conformance", headers={"Host": "attacker.example"})
    assert r.status_code == 400 and r.headers["content-type"].startswith("application/problem+json")
    body = r.json()
    assert body["field"] == "Host" and body["status"] == 400 and "attacker.example" in body["detail"]
    assert _client(tmp_path).get("/conformance", headers={"Host": "attacker.example"}).status_code == 200  # not set: any


@pytest.mark.parametrize("env, line", [
    ({"RAYDUFF_ROOT_PATH": "rayduff"}, "root_path: must be a path starting with /, without query or spaces, got 'rayduff'"),
    ({"RAYDUFF_TRUSTED_HOSTS": "a.*.example"},
     "trusted_hosts: must be host names or *.domain patterns, without scheme or port, got 'a.*.example'"),
    ({"RAYDUFF_TRUSTED_HOSTS": "host:8000"},
     "trusted_hosts: must be host names or *.domain patterns, without scheme or port, got 'host:8000'"),
    ({"RAYDUFF_FORWARDED_ALLOW_IPS": "proxy.lab"},
     "forwarded_allow_ips: must be IP addresses or networks (CIDR), or *, got 'proxy.lab'"),
])
def test_bad_deployment_settings_name_themselves(env, line):
    with pytest.raises(SettingsError) as bad:
        Settings.from_env(env)
    assert str(bad.value) == line


def test_deployment_settings_from_env_and_flags():
    s = Settings.from_env({"RAYDUFF_ROOT_PATH": "/rayduff", "RAYDUFF_FORWARDED_ALLOW_IPS": "10.0.0.5, 192.168.0.0/16",
                           "RAYDUFF_TRUSTED_HOSTS": "rayduff.lab.example"})
    assert s.root_path == "/rayduff" and s.forwarded_allow_list == ["10.0.0.5", "192.168.0.0/16"]
    assert s.trusted_host_list == ["rayduff.lab.example"]
    d = Settings.from_env({})
    assert d.root_path == "" and d.forwarded_allow_list == ["127.0.0.1", "::1"] and d.trusted_host_list is None
    args = build_parser().parse_args(["serve", "--root-path", "/x", "--trusted-hosts", "a", "--forwarded-allow-ips", "*"])
    assert (args.root_path, args.trusted_hosts, args.forwarded_allow_ips) == ("/x", "a", "*")
