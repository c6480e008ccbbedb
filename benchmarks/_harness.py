"""Shared machinery of the service benchmarks: a `rayduff serve` on loopback, submit, wait.

Every job a benchmark submits is computed, never served from the result cache
(service/result_cache.py): :func:`submit` (and :func:`submit_sync`, the same with ``Prefer:
wait``) are the only places that POST an execution request, they set the option ``fresh`` on
every request, and they raise :class:`ServedFromCache` if the job created was served from a
stored result all the same; :func:`wait` checks the job's final
statusInfo again (:func:`check_computed`), and benchmarks that follow a job themselves call
:func:`check_computed` on its last statusInfo. A benchmark that repeats a request (a round of
``scaling.py --repeat``, ``load.py``'s 200 equal small jobs) would otherwise time a lookup: a
request equal to a successful job's is created ``successful`` at once, ``servedFrom`` naming that
job, with no chunk of its own. tests/test_benchmarks_fresh.py checks both, against a live server,
and that no benchmark POSTs past :func:`submit`.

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
        # /health answers while the workers still compile their kernels (worker/warmup.py): a
        # benchmark waits until they are ready, so that no timed job includes a compile
        deadline = time.monotonic() + 900
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                self.log.close()
                text = (self.data / "server.log").read_text()
                self._remove()
                raise RuntimeError(text)
            try:
                r = httpx.get(self.url + "/health", timeout=5)
                if r.status_code == 200:
                    kernels = r.json().get("kernels")
                    if kernels == "ready":
                        return
                    if kernels == "failed":
                        self.stop()
                        raise RuntimeError(f"kernel warm-up failed: {r.json().get('detail')}")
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


class ServedFromCache(RuntimeError):
    """A job a benchmark times was served from the result cache: it computed nothing."""


def with_fresh(inputs: dict) -> dict:
    """``inputs`` (not modified) with the option ``fresh`` set: computed even when a stored result
    of the same request exists (the option every kind has, worker.kind_support.base.FRESH_OPTION)."""
    return {**inputs, "options": {**inputs.get("options", {}), "fresh": True}}


def check_computed(info: dict) -> dict:
    """``info`` (a job's statusInfo) if the job was computed; :class:`ServedFromCache` if it was
    served from a stored result: it names the job it was served from (``servedFrom``, and a
    ``via`` link), or it ended successful without a chunk of its own (``chunksDone`` below
    ``chunks``: a served job records none, a computed one records every chunk before it is
    successful)."""
    via = [link.get("href") for link in info.get("links", []) if link.get("rel") == "via"]
    hollow = info.get("status") == "successful" and info.get("chunksDone", 0) < info.get("chunks", 0)
    if info.get("servedFrom") or via or hollow:
        raise ServedFromCache(f"job {info.get('jobID')} was served from the result cache (servedFrom "
                              f"{info.get('servedFrom')!r}, via {via}, {info.get('chunksDone')} of "
                              f"{info.get('chunks')} chunks its own): the benchmark timed no computation")
    return info


def _post(client: httpx.Client, kind: str, inputs: dict, headers: dict | None = None) -> httpx.Response:
    """POST ``inputs`` as they are (with ``headers``); the answer, raised for an error status.
    Only :func:`submit` and :func:`submit_sync` call it (and the test that shows what a request
    without ``fresh`` gets)."""
    r = client.post(f"/processes/{kind}/execution", json={"inputs": inputs}, headers=headers)
    r.raise_for_status()
    return r


def submit(client: httpx.Client, kind: str, inputs: dict) -> str:
    """Submit ``inputs`` with ``fresh`` set (:func:`with_fresh`); the new job's id, once its
    creation response shows it is to be computed (:func:`check_computed`)."""
    return check_computed(_post(client, kind, with_fresh(inputs)).json())["jobID"]


def _answer(r: httpx.Response) -> dict:
    """What :func:`check_computed` reads of an execute answer: the statusInfo of a 201; of a
    synchronous 200 its results document (whose links name a ``via`` job when it was served
    from a stored result) with the ``jobID`` of its ``Location``."""
    if r.status_code == 201:
        return r.json()
    return {**r.json(), "jobID": r.headers["location"].rstrip("/").rsplit("/", 1)[-1]}


def submit_sync(client: httpx.Client, kind: str, inputs: dict, wait: int) -> tuple[str, httpx.Response]:
    """Submit ``inputs`` with ``fresh`` set and ``Prefer: wait=<wait>`` (synchronous execution
    of a small job); the new job's id and the answer (200 with its results, or 201), once the
    answer shows it is computed, not served (:func:`check_computed`)."""
    info = check_computed(_answer(r := _post(client, kind, with_fresh(inputs), {"Prefer": f"wait={wait}"})))
    return info["jobID"], r


def wait(client: httpx.Client, job: str, timeout: float = 3600) -> dict:
    """The job's statusInfo once it has ended, checked with :func:`check_computed`: each request
    held by the server until then (``?wait=``, 20 s at a time; ``client``'s timeout must be longer)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        info = client.get(f"/jobs/{job}", params={"wait": 20}).json()
        if info["status"] in TERMINAL:
            return check_computed(info)
    raise TimeoutError(job)
