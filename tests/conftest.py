"""Shared test fixtures: a real rayduff server on loopback, and helpers to drive it.

Fixtures (usable by every test module):

* ``live_server`` (session): base URL (``"http://127.0.0.1:PORT"``) of a ``rayduff serve``
  subprocess with a 2-worker LocalCluster and a temporary data folder, started once.
* ``live_server_process`` (session): the :class:`ServerProcess` behind ``live_server``
  (``.data_dir``, ``.log_text()``).
* ``server_factory``: ``server_factory(data_dir=None, **settings) -> ServerProcess`` starts
  more servers (each stopped at the end of the test); ``.kill()`` is SIGKILL.
* ``api``: an ``httpx.Client`` with ``base_url=live_server``.

Helpers (plain functions, ``from conftest import ...``): :func:`free_port`,
:func:`submit`, :func:`wait_job`, :func:`run_job`.

Markers (registered in pyproject.toml): a fixture that starts something says so with
:func:`starts` (``@pytest.fixture`` over ``@starts("live")``), and every test using it, directly
or through another fixture, carries those markers; a test that starts something in its own body
is marked where it is written. ``kernels`` is added here to every ``live`` test and to every test
whose module names anything of ``rayduff_kernels`` or ``worker``; the session warms the kernels
only when a selected test carries it (:func:`pytest_collection_finish`).

Everything binds 127.0.0.1 only.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
import types
from pathlib import Path
from typing import Any

import httpx
import pytest

REPO = Path(__file__).resolve().parent.parent
TERMINAL = ("successful", "failed", "dismissed")


def starts(*markers: str):
    """Mark a fixture function as one that starts something: every test using it carries ``markers``."""
    def starting(func):
        func.rayduff_markers = markers
        return func
    return starting


#: The packages whose code runs the compiled kernels; a test module naming anything of them needs them warm.
KERNEL_PACKAGES = ("rayduff_kernels", "worker")


def _names_kernel_code(module) -> bool:
    def of_kernels(value) -> bool:
        name = value.__name__ if isinstance(value, types.ModuleType) else getattr(value, "__module__", None)
        return isinstance(name, str) and name.split(".")[0] in KERNEL_PACKAGES
    return any(of_kernels(value) for value in vars(module).values())


def _fixture_markers(item) -> set[str]:
    """The markers :func:`starts` put on the fixtures in ``item``'s closure (the definitions it uses)."""
    defs = item._fixtureinfo.name2fixturedefs
    return {marker for name in item.fixturenames if defs.get(name)
            for marker in getattr(defs[name][-1].func, "rayduff_markers", ())}


@pytest.hookimpl(tryfirst=True)  # before -m deselects by them
def pytest_collection_modifyitems(config, items) -> None:
    """Markers by fixture: each test gets the markers of every fixture in its closure (see :func:`starts`)."""
    kernel_modules: dict[str, bool] = {}
    for item in items:
        for marker in _fixture_markers(item):
            item.add_marker(marker)
        module = getattr(item, "module", None)
        if module is not None and module.__name__ not in kernel_modules:
            kernel_modules[module.__name__] = _names_kernel_code(module)
        if item.get_closest_marker("live") or (module is not None and kernel_modules[module.__name__]):
            item.add_marker("kernels")


def pytest_collection_finish(session) -> None:
    """Compile the kernels (or load them from numba's cache) once, before any test's timeout runs,
    and only when a selected test needs them (marker ``kernels``).

    DESIGN CHOICE: on a fresh checkout numba compiles the lockstep runners at their first call,
    about 45 s of CPU on this 2-core machine for the adaptive runner (145 s before issue 20),
    and that call would fall inside whichever test comes first, under its timeout (measured:
    three test_attractors tests failed their 120 s fixture timeout so). Compiled here, the cache
    in rayduff_kernels/__pycache__ serves this process and every server and worker the tests
    start. One tiny call per runner the tests use: adaptive and fixed windows (with the
    half-step check), the sensitivity twins, and the dense trajectory. Even from the cache this
    costs seconds (numba's import and the cache loads), which a run of pure-Python tests (e.g.
    tests/test_architecture.py) does not pay; nor does ``--collect-only``.
    """
    if session.config.option.collectonly or not any(item.get_closest_marker("kernels") for item in session.items):
        return
    import numpy as np

    import rayduff_kernels as rk

    one = {"F": np.array([0.5]), "x0": 0.1}
    rk.simulate(one, rk.ScanOptions(max_transient_periods=20, periods=4, samples=1, check="all"))
    rk.simulate(one, rk.ScanOptions(duration="fixed", transient_periods=1, periods=2, samples=1, check="all"))
    rk.final_state_sensitivity(one, rk.ScanOptions(duration="fixed", transient_periods=1, periods=2, samples=1))
    rk.trajectory(one, periods=1, points_per_period=4)


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_http(url: str, timeout: float = 120.0, proc: subprocess.Popen | None = None, ok=(200,)) -> None:
    """Poll ``url`` until it answers one of ``ok`` (or fail, also if ``proc`` exits)."""
    deadline = time.monotonic() + timeout
    last = None
    while time.monotonic() < deadline:
        if proc is not None and proc.poll() is not None:
            raise RuntimeError(f"process exited with {proc.returncode} before {url} answered")
        try:
            r = httpx.get(url, timeout=5)
            if r.status_code in ok:
                return
            last = f"HTTP {r.status_code}: {r.text[:200]}"
        except httpx.HTTPError as exc:
            last = repr(exc)
        time.sleep(0.2)
    raise TimeoutError(f"{url} did not answer within {timeout}s (last: {last})")


class ServerProcess:
    """``rayduff serve`` in its own process group (so cleanup reaches its worker processes)."""

    def __init__(self, data_dir: Path | str, *, port: int | None = None, workers: int = 2,
                 args: list[str] | None = None, env: dict[str, str] | None = None, up=(200,)):
        self.data_dir = Path(data_dir)
        self.up = tuple(up)  # the /health statuses that mean started (503: up, no worker yet)
        self.port = port or free_port()
        self.workers = workers
        self.args = list(args or [])
        self.env = {**os.environ, **(env or {})}
        self.proc: subprocess.Popen | None = None
        self.log_path = self.data_dir.parent / f"{self.data_dir.name}-server-{self.port}.log"

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    def command(self) -> list[str]:
        return [sys.executable, "-m", "rayduff.cli", "serve", "--host", "127.0.0.1", "--port", str(self.port),
                "--data-dir", str(self.data_dir), "--workers", str(self.workers), "--log-level", "info", *self.args]

    def start(self, timeout: float = 180.0) -> "ServerProcess":
        self.data_dir.mkdir(parents=True, exist_ok=True)
        log = open(self.log_path, "ab")
        self.proc = subprocess.Popen(self.command(), cwd=REPO, env=self.env, stdout=log, stderr=subprocess.STDOUT,
                                     stdin=subprocess.DEVNULL, start_new_session=True)
        log.close()
        try:
            wait_http(self.url + "/health", timeout=timeout, proc=self.proc, ok=self.up)
        except Exception:
            self.stop()
            raise RuntimeError(f"server did not start; its log:\n{self.log_text()[-4000:]}") from None
        return self

    def log_text(self) -> str:
        try:
            return self.log_path.read_text(errors="replace")
        except OSError:
            return ""

    def kill(self) -> None:
        """SIGKILL the service process only (its worker processes die with it)."""
        if self.proc is not None and self.proc.poll() is None:
            self.proc.send_signal(signal.SIGKILL)
            self.proc.wait(timeout=30)
        self._wait_group_gone(30)

    def stop(self, timeout: float = 30.0) -> None:
        """SIGTERM (graceful), then SIGKILL the whole process group if anything is left."""
        if self.proc is None:
            return
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=10)
        if not self._wait_group_gone(10):
            try:
                os.killpg(self.proc.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass

    def _wait_group_gone(self, timeout: float) -> bool:
        if self.proc is None:
            return True
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            try:
                os.killpg(self.proc.pid, 0)
            except ProcessLookupError:
                return True
            except PermissionError:
                return True
            time.sleep(0.1)
        return False


# ---------------------------------------------------------------------- helpers
def submit(url: str, kind: str, inputs: dict[str, Any] | None = None) -> str:
    """POST an execution request; return the job id (asserts 201 and the absolute Location header)."""
    r = httpx.post(f"{url}/processes/{kind}/execution", json={"inputs": inputs or {}}, timeout=30)
    assert r.status_code == 201, r.text
    job_id = r.json()["jobID"]
    assert r.headers["location"] == f"{url}/jobs/{job_id}"
    return job_id


def wait_job(url: str, job_id: str, timeout: float = 180.0, until=TERMINAL, poll: float = 0.2) -> dict:
    """Poll ``GET /jobs/{id}`` until its status is in ``until``; return the statusInfo."""
    deadline = time.monotonic() + timeout
    info: dict = {}
    while time.monotonic() < deadline:
        r = httpx.get(f"{url}/jobs/{job_id}", timeout=30)
        assert r.status_code == 200, r.text
        info = r.json()
        if info["status"] in until:
            return info
        time.sleep(poll)
    raise TimeoutError(f"job {job_id} still {info.get('status')} after {timeout}s: {info}")


def run_job(url: str, kind: str, inputs: dict[str, Any] | None = None, timeout: float = 180.0) -> str:
    """Submit and wait until successful; return the job id."""
    job_id = submit(url, kind, inputs)
    info = wait_job(url, job_id, timeout)
    assert info["status"] == "successful", f"job {job_id} ended {info['status']}: {info.get('message')}"
    return job_id


class NoCompute:
    """An executor for ``create_app(settings, executor=NoCompute(settings))`` under a TestClient
    without its lifespan: the routes enqueue and nothing runs; job stores are the settings' own."""

    ready = type("E", (), {"is_set": staticmethod(lambda: True)})()

    def __init__(self, settings=None):
        self.settings = settings

    def enqueue(self, job_id): pass
    def cancel(self, job_id): pass
    def workers(self): return {}
    def scheduler_address(self): return None

    def store(self, job_id):
        from worker.store import JobStore  # deferred: conftest is imported by kernel-free test runs too

        return JobStore(self.settings.stores, job_id, self.settings.storage_options_dict)


# ---------------------------------------------------------------------- fixtures
@pytest.fixture(scope="session")
@starts("live")
def live_server_process(tmp_path_factory):
    server = ServerProcess(tmp_path_factory.mktemp("rayduff") / "data").start()
    try:
        yield server
    finally:
        server.stop()


@pytest.fixture(scope="session")
def live_server(live_server_process) -> str:
    """Base URL of a running rayduff server (2-worker LocalCluster, temporary data folder)."""
    return live_server_process.url


@pytest.fixture
def api(live_server):
    with httpx.Client(base_url=live_server, timeout=60) as client:
        yield client


@pytest.fixture
@starts("live")
def server_factory(tmp_path):
    started: list[ServerProcess] = []

    def start(data_dir: Path | str | None = None, **kw) -> ServerProcess:
        server = ServerProcess(data_dir or tmp_path / f"data{len(started)}", **kw)
        started.append(server)
        return server.start()

    try:
        yield start
    finally:
        for server in started:
            server.stop()
