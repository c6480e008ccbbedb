"""Must show 2: docker-compose.yml parses and describes the topology (scheduler, two workers,
the API; one image; one shared volume at the same path; health checks; the API port
published), and its very commands, run as separate local processes on loopback (host names
and ports mapped to 127.0.0.1 and free ports, /data to a temporary folder), compute a job
whose result reads back over HTTP equal to the kernels called directly."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import warnings
from pathlib import Path

import httpx
import numpy as np
import pytest
import xarray as xr
import yaml

import rayduff_kernels as rk
from conftest import REPO, free_port, run_job, wait_http
from worker.store import JobStore

pytestmark = pytest.mark.timeout(300)

COMPOSE = REPO / "docker-compose.yml"
ROLES = ("scheduler", "worker-1", "worker-2", "api")


def compose() -> dict:
    return yaml.safe_load(COMPOSE.read_text())


def test_compose_file_describes_the_topology():
    doc = compose()
    services = doc["services"]
    assert set(services) == set(ROLES)
    images = {(s.get("image"), str(s.get("build"))) for s in services.values()}
    assert len(images) == 1 and images.pop()[1] == "."  # one image, built from the repo's Dockerfile
    assert (REPO / "Dockerfile").is_file()
    for name, s in services.items():
        assert "rayduff-data:/data" in s["volumes"], name  # the same volume at the same path everywhere
        assert s["healthcheck"]["test"][0] == "CMD", name
    assert "rayduff-data" in doc["volumes"]
    sched, api = services["scheduler"]["command"], services["api"]["command"]
    assert sched[:2] == ["dask", "scheduler"] and sched[sched.index("--port") + 1] == "8786"
    for w in ("worker-1", "worker-2"):
        cmd = services[w]["command"]
        assert cmd[:3] == ["dask", "worker", "tcp://scheduler:8786"]
        assert services[w]["depends_on"]["scheduler"]["condition"] == "service_healthy"
    assert api[:2] == ["rayduff", "serve"]
    assert api[api.index("--scheduler") + 1] == "tcp://scheduler:8786"
    assert api[api.index("--data-dir") + 1] == "/data"
    port = api[api.index("--port") + 1]
    assert f"{port}:{port}" in services["api"]["ports"]
    dockerfile = (REPO / "Dockerfile").read_text()
    assert "pip install ." in dockerfile and "warm_kernels" in dockerfile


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


def test_compose_commands_run_as_local_processes(tmp_path):
    services = compose()["services"]
    data = tmp_path / "data"
    data.mkdir()
    procs: list[subprocess.Popen] = []
    logs = {}

    def start(role: str, ports: dict[str, int]) -> None:
        log = open(tmp_path / f"{role}.log", "wb")
        logs[role] = tmp_path / f"{role}.log"
        procs.append(subprocess.Popen(localize(services[role]["command"], ports, data), cwd=REPO, stdout=log,
                                      stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, start_new_session=True))
        log.close()

    sched_ports = {"8786": free_port(), "8787": free_port()}
    api_port = free_port()
    try:
        start("scheduler", sched_ports)
        wait_http(f"http://127.0.0.1:{sched_ports['8787']}/health", timeout=60, proc=procs[-1])
        worker_health = []
        for role in ("worker-1", "worker-2"):
            ports = {**sched_ports, "8788": free_port()}
            start(role, ports)
            worker_health.append(f"http://127.0.0.1:{ports['8788']}/health")
        for url in worker_health:
            wait_http(url, timeout=60)
        start("api", {**sched_ports, "8000": api_port})
        url = f"http://127.0.0.1:{api_port}"
        wait_http(url + "/health", timeout=90, proc=procs[-1])
        health = httpx.get(url + "/health").json()
        assert health["workers"] == 2 and health["scheduler"] == f"tcp://127.0.0.1:{sched_ports['8786']}", health

        inputs = {"axes": {"F": {"start": 0.0, "stop": 2.0, "num": 8}},
                  "options": {"transient_periods": 20, "periods": 30, "chunk_points": 2}}
        job_id = run_job(url, "lyapunov", inputs, timeout=120)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            ds = xr.open_zarr(f"{url}/jobs/{job_id}/zarr").load()
        direct = rk.simulate({"F": np.linspace(0, 2, 8)}, rk.ScanOptions(transient_periods=20, periods=30, samples=1))
        for name in ("lle", "lle2", "regime", "period", "resolved"):
            np.testing.assert_array_equal(ds[name].values, direct[name], err_msg=name)
        # the chunks were computed by the two dask workers, into the shared folder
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
