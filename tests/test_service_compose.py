"""docker-compose.yml parses and describes the topology (a scheduler, the workers as replicas of one
service, the API with a bearer token published on loopback; one image; one shared volume at the
same path; health checks), docker-compose.hostnet.yml changes only its addresses, and its very
commands, run as separate local processes on loopback (host names and ports mapped to 127.0.0.1
and free ports, /data to a temporary folder, the worker command started once per replica, the
API with its compose environment), compute a job whose result reads back over HTTP equal to the
kernels called directly. tests/test_container.py runs the same stack in containers."""

from __future__ import annotations

import os
import re
import secrets
import signal
import subprocess
import sys
import time
import warnings
from pathlib import Path

import httpx
import numpy as np
import pytest
import xarray as xr
import yaml

import rayduff_kernels as rk
from conftest import REPO, free_port, wait_http
from worker.store import JobStore

pytestmark = pytest.mark.timeout(300)

COMPOSE = REPO / "docker-compose.yml"
HOSTNET = REPO / "docker-compose.hostnet.yml"
ROLES = ("scheduler", "worker", "api")
TOKEN = "compose-test-" + secrets.token_hex(8)

_VAR = re.compile(r"\$\{(\w+)(?::([-?])([^}]*))?\}")


def interpolate(value, env: dict[str, str]):
    """Compose's variable substitution (``${VAR}``, ``${VAR:-default}``, ``${VAR:?error}``) over a
    parsed document; an unset ``:?`` variable raises ``ValueError`` with its message."""
    if isinstance(value, dict):
        return {k: interpolate(v, env) for k, v in value.items()}
    if isinstance(value, list):
        return [interpolate(v, env) for v in value]
    if not isinstance(value, str):
        return value

    def sub(m: re.Match) -> str:
        name, op, arg = m.groups()
        if env.get(name):
            return env[name]
        if op == "?":
            raise ValueError(f"{name}: {arg}")
        return arg if op == "-" else ""

    return _VAR.sub(sub, value)


def compose(path: Path = COMPOSE, **env: str) -> dict:
    return interpolate(yaml.safe_load(path.read_text()), {"RAYDUFF_TOKEN": TOKEN, **env})


def test_compose_file_describes_the_topology():
    doc = compose()
    services = doc["services"]
    assert set(services) == set(ROLES)
    images = {(s["image"], s["build"]["context"], s["build"]["network"]) for s in services.values()}
    assert images == {("rayduff:latest", ".", "host")}  # one image, built from the repo's Dockerfile
    assert {s["build"]["args"]["BASE_IMAGE"] for s in services.values()} == {"python:3.11-slim"}
    assert (REPO / "Dockerfile").is_file()
    for name, s in services.items():
        assert "rayduff-data:/data" in s["volumes"], name  # the same volume at the same path everywhere
        assert s["healthcheck"]["test"][0] == "CMD", name
        assert "container_name" not in s, name  # a fixed name would keep a service from scaling
    assert "rayduff-data" in doc["volumes"]
    sched, api = services["scheduler"]["command"], services["api"]["command"]
    assert sched[:2] == ["dask", "scheduler"] and sched[sched.index("--port") + 1] == "8786"

    # the workers: one service, started as replicas (2 by default, RAYDUFF_WORKERS more)
    worker = services["worker"]
    assert worker["deploy"]["replicas"] == "2"
    assert compose(RAYDUFF_WORKERS="5")["services"]["worker"]["deploy"]["replicas"] == "5"
    assert worker["command"][:3] == ["dask", "worker", "tcp://scheduler:8786"]
    assert "--name" not in worker["command"]  # the scheduler refuses a second worker of the same name
    assert worker["depends_on"]["scheduler"]["condition"] == "service_healthy"

    # the API: all interfaces of its container, so a token is required; published on loopback
    assert api[:2] == ["rayduff", "serve"] and api[api.index("--host") + 1] == "0.0.0.0"
    assert api[api.index("--scheduler") + 1] == "tcp://scheduler:8786"
    assert api[api.index("--data-dir") + 1] == "/data"
    assert services["api"]["environment"]["RAYDUFF_TOKEN"] == TOKEN
    with pytest.raises(ValueError, match="RAYDUFF_TOKEN"):
        interpolate(yaml.safe_load(COMPOSE.read_text()), {})
    port = api[api.index("--port") + 1]
    assert services["api"]["ports"] == [f"127.0.0.1:{port}:{port}"]
    assert compose(RAYDUFF_PUBLISH="0.0.0.0")["services"]["api"]["ports"] == [f"0.0.0.0:{port}:{port}"]

    # the image: base image as a build argument; dependencies installed before the sources come in
    lines = [ln.strip() for ln in (REPO / "Dockerfile").read_text().splitlines()]
    at = {key: next(i for i, ln in enumerate(lines) if ln.startswith(key)) for key in (
        "ARG BASE_IMAGE=python:3.11-slim", "FROM ${BASE_IMAGE}", "COPY pyproject.toml", "&& pip install -r",
        "COPY rayduff_kernels", "COPY worker", "COPY service", "RUN pip install --no-deps")}
    assert list(at.values()) == sorted(at.values()), at
    assert not any(ln.startswith("COPY") for ln in lines[at["COPY pyproject.toml"] + 1:at["&& pip install -r"]])
    assert "warm_kernels" in "\n".join(lines)


ADDRESS_FLAGS = {"--host", "--port", "--dashboard-address", "--scheduler"}


def split(cmd: list[str]) -> tuple[list[str], dict[str, str]]:
    """A command as (program and positional arguments, {flag: value}); every flag here takes a value."""
    positional, flags, i = [], {}, 0
    while i < len(cmd):
        if cmd[i].startswith("--"):
            flags[cmd[i]], i = cmd[i + 1], i + 2
        else:
            positional.append(cmd[i])
            i += 1
    return positional, flags


def test_hostnet_override_changes_only_addresses():
    base = compose()["services"]
    host = compose(HOSTNET)["services"]
    assert set(host) == set(ROLES)
    for role in ROLES:
        assert host[role]["network_mode"] == "host", role
        (b_pos, b_flags), (h_pos, h_flags) = split(base[role]["command"]), split(host[role]["command"])
        assert [p.replace("tcp://scheduler:", "tcp://127.0.0.1:") for p in b_pos] == h_pos, role
        assert set(h_flags) == set(b_flags) | {"--host"}, role  # same flags; workers get --host too
        for flag, value in h_flags.items():
            if flag in ADDRESS_FLAGS:
                assert value == "127.0.0.1" or value.isdigit() or re.fullmatch(r"(tcp://)?127\.0\.0\.1:\d+", value), \
                    (role, flag, value)
            else:
                assert value == b_flags[flag], (role, flag)
    # replicas bind no fixed port: dask picks free ones
    worker = split(host["worker"]["command"])[1]
    assert worker["--dashboard-address"] == "127.0.0.1:0" and "--worker-port" not in worker
    ports = compose(HOSTNET, RAYDUFF_SCHEDULER_PORT="1234", RAYDUFF_API_PORT="4321")["services"]
    assert "tcp://127.0.0.1:1234" in ports["worker"]["command"] and "4321" in ports["api"]["command"]


def localize(cmd: list[str], ports: dict[str, int], data: Path) -> list[str]:
    """A compose command as a local process: same program and flags, loopback and free ports.

    ``dask``/``rayduff`` run from this interpreter (their console scripts' modules);
    ``0.0.0.0`` and the service name ``scheduler`` become 127.0.0.1, container ports become
    free local ports, ``/data`` the shared temporary folder; a worker gets ``--host
    127.0.0.1`` so it listens on loopback only.
    """
    out: list[str] = []
    for arg in cmd:
        a = arg.replace("tcp://scheduler:8786", f"tcp://127.0.0.1:{ports['8786']}")
        a = a.replace("0.0.0.0", "127.0.0.1")
        if a == "/data":
            a = str(data)
        elif a in ports:
            a = str(ports[a])
        elif a.startswith(":") and a[1:] in ports:
            a = f"127.0.0.1:{ports[a[1:]]}"
        out.append(a)
    program = {"dask": [sys.executable, "-m", "dask"], "rayduff": [sys.executable, "-m", "rayduff.cli"]}[out[0]]
    out = program + out[1:]
    if cmd[:2] == ["dask", "worker"] and "--host" not in cmd:
        out += ["--host", "127.0.0.1"]
    return out


@pytest.mark.live
def test_compose_commands_run_as_local_processes(tmp_path):
    services = compose()["services"]
    data = tmp_path / "data"
    data.mkdir()
    procs: list[subprocess.Popen] = []

    def start(role: str, ports: dict[str, int], n: int = 0) -> None:
        log = open(tmp_path / f"{role}-{n}.log", "wb")
        env = {**os.environ, **services[role].get("environment", {})}
        procs.append(subprocess.Popen(localize(services[role]["command"], ports, data), cwd=REPO, env=env,
                                      stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                      start_new_session=True))
        log.close()

    sched_ports = {"8786": free_port(), "8787": free_port()}
    api_port = free_port()
    replicas = int(services["worker"]["deploy"]["replicas"])
    auth = {"Authorization": f"Bearer {TOKEN}"}
    try:
        start("scheduler", sched_ports)
        wait_http(f"http://127.0.0.1:{sched_ports['8787']}/health", timeout=60, proc=procs[-1])
        worker_health = []
        for n in range(replicas):  # the one worker command, once per replica
            ports = {**sched_ports, "8788": free_port()}
            start("worker", ports, n)
            worker_health.append(f"http://127.0.0.1:{ports['8788']}/health")
        for health_url in worker_health:
            wait_http(health_url, timeout=60)
        start("api", {**sched_ports, "8000": api_port})
        url = f"http://127.0.0.1:{api_port}"
        wait_http(url + "/health", timeout=90, proc=procs[-1])
        health = httpx.get(url + "/health").json()
        assert health["workers"] == replicas == 2, health
        assert health["scheduler"] == f"tcp://127.0.0.1:{sched_ports['8786']}", health
        assert httpx.get(url + "/jobs", timeout=10).status_code == 401  # the compose environment's token

        inputs = {"axes": {"F": {"start": 0.0, "stop": 2.0, "num": 8}},
                  "options": {"transient_periods": 20, "periods": 30, "chunk_points": 2}}
        r = httpx.post(f"{url}/processes/lyapunov/execution", json={"inputs": inputs}, headers=auth, timeout=30)
        assert r.status_code == 201, r.text
        job_id = r.json()["jobID"]
        deadline, info = time.monotonic() + 120, {}
        while time.monotonic() < deadline:
            info = httpx.get(f"{url}/jobs/{job_id}", params={"wait": 30}, headers=auth, timeout=40).json()
            if info["status"] in ("successful", "failed", "dismissed"):
                break
        assert info["status"] == "successful", info
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            ds = xr.open_zarr(f"{url}/jobs/{job_id}/zarr", storage_options={"headers": auth}).load()
        direct = rk.simulate({"F": np.linspace(0, 2, 8)}, rk.ScanOptions(transient_periods=20, periods=30, samples=1))
        for name in ("lle", "lle2", "regime", "period", "resolved"):
            np.testing.assert_array_equal(ds[name].values, direct[name], err_msg=name)
        # the chunks were computed by the replicas, into the shared folder
        records = JobStore(str(data.resolve() / "jobs"), job_id).chunk_records()
        assert len(records) == 4
        used = {r[0]["worker"] for r in records.values()}
        assert used <= set(health["worker_addresses"]) and used
    finally:
        for p in reversed(procs):
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)
        for p in reversed(procs):
            try:
                p.wait(timeout=30)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait(timeout=10)
