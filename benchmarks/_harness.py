"""Shared machinery of the service benchmarks: a `rayduff serve` on loopback, submit, wait.

Everything binds 127.0.0.1; request loops are bounded in count and time by their callers.
"""

from __future__ import annotations

import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import httpx

REPO = Path(__file__).resolve().parent.parent
TERMINAL = ("successful", "failed", "dismissed")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Server:
    """`rayduff serve --workers N` in its own process group, with a temporary data folder.

    The folder (ledger, stores, ``server.log``) is removed at :meth:`stop` unless ``keep`` is
    true or the environment sets ``RAYDUFF_BENCH_KEEP=1`` (then its path is printed to stderr).
    """

    def __init__(self, workers: int, extra: list[str] | None = None, *, keep: bool = False):
        self.keep = keep or os.environ.get("RAYDUFF_BENCH_KEEP") == "1"
        self.port = free_port()
        self.data = Path(tempfile.mkdtemp(prefix="rayduff-bench-"))
        cmd = [sys.executable, "-m", "rayduff.cli", "serve", "--host", "127.0.0.1", "--port", str(self.port),
               "--data-dir", str(self.data), "--workers", str(workers), "--log-level", "warning", *(extra or [])]
        self.log = open(self.data / "server.log", "wb")
        self.proc = subprocess.Popen(cmd, cwd=REPO, stdout=self.log, stderr=subprocess.STDOUT,
                                     stdin=subprocess.DEVNULL, start_new_session=True)
        self.url = f"http://127.0.0.1:{self.port}"
        deadline = time.monotonic() + 180
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                self.log.close()
                text = (self.data / "server.log").read_text()
                self._remove()
                raise RuntimeError(text)
            try:
                if httpx.get(self.url + "/health", timeout=2).status_code == 200:
                    return
            except httpx.HTTPError:
                pass
            time.sleep(0.2)
        self.stop()
        raise TimeoutError("server did not start")

    def stop(self) -> None:
        if self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGTERM)
            try:
                self.proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait(timeout=30)
        self.log.close()
        self._remove()

    def _remove(self) -> None:
        if self.keep:
            print(f"server data kept in {self.data}", file=sys.stderr)
        else:
            shutil.rmtree(self.data, ignore_errors=True)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.stop()


def submit(client: httpx.Client, kind: str, inputs: dict) -> str:
    r = client.post(f"/processes/{kind}/execution", json={"inputs": inputs})
    r.raise_for_status()
    return r.json()["jobID"]


def wait(client: httpx.Client, job: str, timeout: float = 3600) -> dict:
    """The job's statusInfo once it has ended: each request held by the server until then
    (``?wait=``, 20 s at a time; ``client``'s timeout must be longer)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        info = client.get(f"/jobs/{job}", params={"wait": 20}).json()
        if info["status"] in TERMINAL:
            return info
    raise TimeoutError(job)
