"""docker-compose.objectstore.yml read without docker: the topology (an S3 server, a scheduler, the
workers as replicas, the API), no volume but the API's ledger, every address on loopback, dask's
TLS in each role's environment (its own certificate variables, the PEM text from
RAYDUFF_TLS_CERT/KEY), the object store's credentials taken from the caller's environment and
given only to the roles that touch job stores, and refused without them. s3-server/serve.py, the
S3 container's program, run here: it makes its buckets, serves them and ends on SIGTERM, and names
a bucket S3 refuses. tests/test_objectstore_stack.py runs the stack itself.
"""

from __future__ import annotations

import signal
import subprocess
import sys

import httpx
import pytest
import s3fs
import yaml

from conftest import REPO, free_port, wait_http
from test_service_compose import interpolate, split

pytestmark = pytest.mark.timeout(120)

STACK_FILE = REPO / "docker-compose.objectstore.yml"
SERVE = REPO / "s3-server" / "serve.py"
CERT, KEY = "-----BEGIN CERTIFICATE-----\nAAAA\n-----END CERTIFICATE-----\n", "-----BEGIN PRIVATE KEY-----\nBBBB\n"
ENV = {"RAYDUFF_TOKEN": "objectstore-test-token", "RAYDUFF_TLS_CERT": CERT, "RAYDUFF_TLS_KEY": KEY,
       "AWS_ACCESS_KEY_ID": "key-from-env", "AWS_SECRET_ACCESS_KEY": "secret-from-env"}
TLS = "DASK_DISTRIBUTED__COMM__TLS__"


def stack(**env: str) -> dict:
    return interpolate(yaml.safe_load(STACK_FILE.read_text()), {**ENV, **env})


def test_the_stack_shares_no_volume_and_listens_on_loopback():
    doc = stack()
    services = doc["services"]
    assert set(services) == {"s3", "scheduler", "worker", "api"}
    assert all(s["network_mode"] == "host" and "ports" not in s for s in services.values())
    assert {name: s.get("volumes", []) for name, s in services.items()} == {
        "s3": [], "scheduler": [], "worker": [], "api": ["rayduff-ledger:/data"]}
    assert set(doc["volumes"]) == {"rayduff-ledger"}
    assert services["scheduler"]["tmpfs"] == services["worker"]["tmpfs"] == ["/data"]  # no anonymous volume
    assert services["worker"]["deploy"]["replicas"] == "2"
    assert {s["image"] for n, s in services.items() if n != "s3"} == {"rayduff:latest"}
    assert services["s3"]["build"]["context"] == "s3-server" and (REPO / "s3-server" / "Dockerfile").is_file()

    commands = {name: split(s["command"]) for name, s in services.items()}
    assert commands["s3"][1] == {"--host": "127.0.0.1", "--port": "9000"}
    assert commands["scheduler"][1]["--host"] == "tls://127.0.0.1"
    assert commands["worker"][0][:3] == ["dask", "worker", "tls://127.0.0.1:8786"]
    assert commands["api"][1]["--scheduler"] == "tls://127.0.0.1:8786"
    for name, (_, flags) in commands.items():
        for flag in ("--host", "--dashboard-address"):
            if flag in flags:
                assert flags[flag].rsplit("//", 1)[-1].split(":")[0] == "127.0.0.1", (name, flag)
    ported = stack(RAYDUFF_SCHEDULER_PORT="1234", RAYDUFF_S3_PORT="4321", RAYDUFF_BUCKET="other")["services"]
    assert ported["worker"]["command"][2] == "tls://127.0.0.1:1234"
    assert ported["s3"]["command"][-1] == "other"
    assert split(ported["api"]["command"])[1]["--store-root"] == "s3://other/jobs"
    assert ported["api"]["environment"]["AWS_ENDPOINT_URL"] == ported["worker"]["environment"]["AWS_ENDPOINT_URL"] \
        == "http://127.0.0.1:4321"


def test_each_role_gets_its_tls_pair_and_only_the_store_roles_get_credentials():
    services = stack()["services"]
    role = {"scheduler": "SCHEDULER", "worker": "WORKER", "api": "CLIENT"}  # the api is a dask client
    for name, dask_role in role.items():
        env = services[name]["environment"]
        assert env["DASK_DISTRIBUTED__COMM__REQUIRE_ENCRYPTION"] == "True", name
        assert env[TLS + "CA_FILE"] == CERT, name
        assert env[f"{TLS}{dask_role}__CERT"] == CERT and env[f"{TLS}{dask_role}__KEY"] == KEY, name
        others = {k for k in env if k.startswith(TLS)} - {TLS + "CA_FILE", f"{TLS}{dask_role}__CERT",
                                                          f"{TLS}{dask_role}__KEY"}
        assert not others, (name, others)
    for name in ("worker", "api"):
        env = services[name]["environment"]
        assert (env["AWS_ACCESS_KEY_ID"], env["AWS_SECRET_ACCESS_KEY"]) == ("key-from-env", "secret-from-env")
    assert not any(k.startswith("AWS_") for k in services["scheduler"]["environment"])  # it reads no store
    assert "environment" not in services["s3"]
    assert services["api"]["environment"]["RAYDUFF_TOKEN"] == ENV["RAYDUFF_TOKEN"]

    # the secrets are the caller's: none is written in the file, and the stack is refused without one
    raw = yaml.safe_load(STACK_FILE.read_text())
    for name in ("RAYDUFF_TLS_CERT", "RAYDUFF_TLS_KEY", "AWS_ACCESS_KEY_ID", "AWS_SECRET_ACCESS_KEY", "RAYDUFF_TOKEN"):
        with pytest.raises(ValueError, match=name):
            interpolate(raw, {k: v for k, v in ENV.items() if k != name})
    assert "-----BEGIN" not in STACK_FILE.read_text()


@pytest.mark.live
def test_the_s3_server_makes_its_buckets_and_stops_on_sigterm(tmp_path):
    port = free_port()
    proc = subprocess.Popen([sys.executable, str(SERVE), "--port", str(port), "rayduff-one", "rayduff-two"],
                            stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, stdin=subprocess.DEVNULL, text=True)
    try:
        wait_http(f"http://127.0.0.1:{port}/rayduff-two", timeout=30, proc=proc)  # its bucket listed
        assert proc.stdout.readline().startswith(f"ready: s3 on http://127.0.0.1:{port}")
        fs = s3fs.S3FileSystem(endpoint_url=f"http://127.0.0.1:{port}", key="k", secret="s", use_listings_cache=False)
        assert sorted(fs.ls("")) == ["rayduff-one", "rayduff-two"]
        fs.pipe("rayduff-one/a/b", b"payload")
        assert fs.cat("rayduff-one/a/b") == b"payload"
        # the container's health check: HEAD of its bucket, 200 once made (404 for one that is not)
        assert httpx.head(f"http://127.0.0.1:{port}/rayduff-two", timeout=10).status_code == 200
        assert httpx.head(f"http://127.0.0.1:{port}/rayduff-none", timeout=10).status_code == 404
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=10) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=10)

    bad = subprocess.run([sys.executable, str(SERVE), "--port", str(free_port()), "ab"], capture_output=True,
                         text=True, timeout=60)
    assert bad.returncode == 2
    assert bad.stderr.strip().splitlines()[-1] == "serve.py: error: BUCKET 'ab': The specified bucket is not valid."
