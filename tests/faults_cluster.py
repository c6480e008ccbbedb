"""A dask cluster of separate processes on loopback, for the fault tests: one ``dask
scheduler`` and ``dask worker`` processes (no nanny, so killing one kills that worker), each
in its own process group and log file. Every process is stopped at :meth:`close`."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from conftest import REPO, free_port

__all__ = ["LocalProcesses", "direct_lyapunov", "wait_for"]


def wait_for(predicate, timeout: float, what: str, poll: float = 0.05):
    """Poll ``predicate()`` until truthy (returned) or fail after ``timeout`` seconds."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(poll)
    raise TimeoutError(f"{what}: not within {timeout}s")


class LocalProcesses:
    def __init__(self, folder: Path):
        self.folder = Path(folder)
        self.folder.mkdir(parents=True, exist_ok=True)
        self.port = free_port()
        self.procs: list[subprocess.Popen] = []
        self.scheduler: subprocess.Popen | None = None
        self.workers: dict[str, subprocess.Popen] = {}

    @property
    def address(self) -> str:
        return f"tcp://127.0.0.1:{self.port}"

    def _start(self, name: str, args: list[str]) -> subprocess.Popen:
        log = open(self.folder / f"{name}.log", "ab")
        proc = subprocess.Popen([sys.executable, "-m", "dask", *args], cwd=REPO, stdout=log, stderr=subprocess.STDOUT,
                                stdin=subprocess.DEVNULL, start_new_session=True, env={**os.environ})
        log.close()
        self.procs.append(proc)
        return proc

    def start_scheduler(self, timeout: float = 60) -> None:
        self.scheduler = self._start("scheduler", ["scheduler", "--host", "127.0.0.1", "--port", str(self.port),
                                                   "--no-dashboard", "--no-show"])

        def listening():
            if self.scheduler.poll() is not None:
                raise RuntimeError(f"scheduler exited: {self.log('scheduler')[-2000:]}")
            with socket.socket() as s:
                s.settimeout(0.5)
                return s.connect_ex(("127.0.0.1", self.port)) == 0

        wait_for(listening, timeout, "scheduler listening", poll=0.1)

    def start_worker(self, name: str) -> subprocess.Popen:
        proc = self._start(name, ["worker", self.address, "--name", name, "--nthreads", "1", "--no-nanny",
                                  "--host", "127.0.0.1", "--no-dashboard", "--death-timeout", "120"])
        self.workers[name] = proc
        return proc

    def n_workers(self) -> int:
        from distributed import Client

        with Client(self.address, timeout="20s") as c:
            return len(c.nthreads())

    def wait_workers(self, n: int, timeout: float = 90) -> None:
        wait_for(lambda: self.n_workers() >= n, timeout, f"{n} workers", poll=0.5)

    def kill(self, proc: subprocess.Popen) -> None:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)

    def log(self, name: str) -> str:
        try:
            return (self.folder / f"{name}.log").read_text(errors="replace")
        except OSError:
            return ""

    def close(self) -> None:
        for p in reversed(self.procs):
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)
        for p in reversed(self.procs):
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait(timeout=10)


def direct_lyapunov(F: np.ndarray, **options) -> dict[str, np.ndarray]:
    """The kernels called directly on the whole axis (what every service result must equal)."""
    import rayduff_kernels as rk

    return rk.simulate({"F": F}, rk.ScanOptions(samples=1, **options))
