"""Docker and compose for the container tests, as every one of them starts it.

One place for the skip (or, under CI, the failure) where docker, its daemon, a compose
implementation or a base image is missing; the compose command found here; commands run from
the checkout with their output kept for the failure message; and the sockets a stack's
containers listen on (read from the host: each container's processes, through psutil).

Needs a docker daemon, a compose implementation (Debian's ``docker-compose``, or the ``docker
compose`` plugin) and a base image: ``$RAYDUFF_BASE_IMAGE``, else ``rayduff-base:bookworm``
(made by ``.ci/base-image`` from Debian's packages), else ``python:3.11-slim`` if present.
``.ci/run`` provides them all.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import time

import httpx
import psutil
import pytest

from conftest import REPO

__all__ = ["BASE_CANDIDATES", "unavailable", "ok", "compose_command", "base_image", "require_docker", "run",
           "wait_for_workers", "container_pids", "listening"]

BASE_CANDIDATES = ("rayduff-base:bookworm", "python:3.11-slim")


def unavailable(reason: str):
    """Skip the test, or fail it under CI (``CI`` set), where ``.ci/run`` provides what it needs."""
    if os.environ.get("CI"):
        pytest.fail(f"{reason}; CI is set, so this is a failure, not a skip (.ci/run provides it)")
    pytest.skip(reason)


def ok(*cmd: str) -> bool:
    try:
        return subprocess.run(cmd, capture_output=True, timeout=60).returncode == 0
    except (OSError, subprocess.TimeoutExpired):
        return False


def compose_command() -> list[str] | None:
    """The compose implementation here: Debian's ``docker-compose``, else the ``docker compose`` plugin."""
    if shutil.which("docker-compose") and ok("docker-compose", "version"):
        return ["docker-compose"]
    if ok("docker", "compose", "version"):
        return ["docker", "compose"]
    return None


def base_image() -> str | None:
    if os.environ.get("RAYDUFF_BASE_IMAGE"):
        return os.environ["RAYDUFF_BASE_IMAGE"]
    return next((tag for tag in BASE_CANDIDATES if ok("docker", "image", "inspect", tag)), None)


def require_docker() -> tuple[list[str], str]:
    """(compose command, base image), or the test skips (fails under CI) naming what is missing."""
    if not shutil.which("docker"):
        unavailable("no docker command (Debian package docker.io)")
    if not ok("docker", "info"):
        unavailable("the docker daemon does not answer (dockerd not running?)")
    compose = compose_command()
    if compose is None:
        unavailable("no compose implementation (Debian package docker-compose)")
    base = base_image()
    if base is None:
        unavailable(f"no base image ({' or '.join(BASE_CANDIDATES)}; .ci/base-image makes the first)")
    return compose, base


def run(cmd: list[str], env: dict, timeout: float, check: bool = True) -> subprocess.CompletedProcess:
    """``cmd`` from the checkout; with ``check``, an exit status but 0 fails with the output's tail."""
    p = subprocess.run(cmd, cwd=REPO, env=env, capture_output=True, text=True, timeout=timeout,
                       stdin=subprocess.DEVNULL)
    if check and p.returncode != 0:
        raise AssertionError(f"{' '.join(cmd)} exited {p.returncode}:\n{p.stdout[-3000:]}\n{p.stderr[-3000:]}")
    return p


def wait_for_workers(url: str, workers: int, timeout: float) -> dict:
    """The API's /health once it answers 200 with ``workers`` workers (AssertionError after ``timeout`` s)."""
    deadline, health = time.monotonic() + timeout, {}
    while time.monotonic() < deadline:
        try:
            r = httpx.get(url + "/health", timeout=5)
            health = r.json()
            if r.status_code == 200 and health["workers"] == workers:
                return health
        except httpx.HTTPError:
            pass
        time.sleep(0.5)
    raise AssertionError(f"the API did not report {workers} workers within {timeout:.0f} s: {health}")


def container_pids(container_id: str) -> set[int]:
    """The host's ids of the processes of a running container (its first process and descendants)."""
    pid = int(subprocess.run(["docker", "inspect", "-f", "{{.State.Pid}}", container_id], capture_output=True,
                             text=True, check=True).stdout)
    proc = psutil.Process(pid)
    return {proc.pid, *(c.pid for c in proc.children(recursive=True))}


def listening(container_ids: list[str]) -> set[tuple[str, int]]:
    """(address, port) of every TCP socket listened on by the processes of these containers."""
    pids = set().union(*(container_pids(cid) for cid in container_ids))
    return {(c.laddr.ip, c.laddr.port) for c in psutil.net_connections("tcp")
            if c.status == psutil.CONN_LISTEN and c.pid in pids}
