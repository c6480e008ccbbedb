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
import warnings
from pathlib import Path

import numpy as np
import xarray as xr

from conftest import REPO, free_port

__all__ = ["LocalProcesses", "direct_lyapunov", "wait_for", "N", "INPUTS", "COMPARED", "CHUNKS", "TASKS", "start_job_on_cluster",
           "assert_equals_direct", "assert_each_chunk_once"]

#: The job the cluster fault tests run: a 256-point Lyapunov curve in 16 chunks (~0.5 s each)
#: and one check task (the ~10 % of points the half-step check recomputes: one step count,
#: fewer than 64, so one lockstep block).
N = 256
F_STOP = 0.3
PARAMS = {"x0": 0.5, "v0": 0.0}
OPTIONS = {"transient_periods": 1000, "periods": 1500}
INPUTS = {"params": PARAMS, "axes": {"F": {"start": 0.0, "stop": F_STOP, "num": N}},
          "options": {"chunk_points": 16, **OPTIONS}}
CHUNKS = 16
TASKS = CHUNKS + 1
COMPARED = ("lle", "lle2", "lle_stderr", "div_mean", "regime", "period", "escape_time", "resolved")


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

    def _start(self, name: str, args: list[str], module: str = "dask", env: dict[str, str] | None = None) -> subprocess.Popen:
        log = open(self.folder / f"{name}.log", "ab")
        proc = subprocess.Popen([sys.executable, "-m", module, *args], cwd=REPO, stdout=log, stderr=subprocess.STDOUT,
                                stdin=subprocess.DEVNULL, start_new_session=True, env=env or {**os.environ})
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

    def start_rayduff_worker(self, name: str, env: dict[str, str]) -> subprocess.Popen:
        """``rayduff worker`` joining this scheduler, in the process environment ``env`` (its own)."""
        proc = self._start(name, ["worker", self.address, "--name", name, "--nthreads", "1", "--host", "127.0.0.1",
                                  "--connect-timeout", "30s"], module="rayduff.cli", env=env)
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

    return rk.simulate({**PARAMS, "F": F}, rk.ScanOptions(samples=1, **{**OPTIONS, **options}))


def rk_checked(F: np.ndarray) -> int:
    """How many points of the axis the half-step check recomputes."""
    import rayduff_kernels as rk

    return int(rk.check_selection({**PARAMS, "F": F}, rk.ScanOptions(samples=1, **OPTIONS)).sum())


def start_job_on_cluster(server_factory, tmp_path: Path):
    """A scheduler, workers w1 and w2, a service pointed at them, and :data:`INPUTS` submitted.

    Returns ``(cluster, server, data_dir, job_id, store)``; the caller closes ``cluster``.
    """
    from conftest import submit
    from worker.store import JobStore

    cluster = LocalProcesses(tmp_path / "cluster")
    try:
        cluster.start_scheduler()
        for name in ("w1", "w2"):
            cluster.start_worker(name)
        cluster.wait_workers(2)
        data = tmp_path / "data"
        server = server_factory(data, args=["--scheduler", cluster.address])
        job_id = submit(server.url, "lyapunov", INPUTS)
    except BaseException:
        cluster.close()
        raise
    return cluster, server, data, job_id, JobStore(str(data.resolve() / "jobs"), job_id)


def assert_equals_direct(url: str, job_id: str, n: int = N) -> None:
    """Nothing lost or altered: the job's store over HTTP equals the kernels on the whole axis
    (``n`` points of F from 0 to F_STOP)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ds = xr.open_zarr(f"{url}/jobs/{job_id}/zarr").load()
    direct = direct_lyapunov(np.linspace(0.0, F_STOP, n))
    for name in COMPARED:
        np.testing.assert_array_equal(ds[name].values, direct[name], err_msg=name)


def assert_each_chunk_once(store, data: Path, job_id: str) -> dict:
    """Every chunk recorded exactly once, in the store and in the ledger; returns the records."""
    from service.ledger import Ledger

    records = store.chunk_records()
    F = np.linspace(0.0, F_STOP, N)
    assert 0 < rk_checked(F) < 64
    assert sorted(records) == list(range(TASKS))
    assert all(len(r) == 1 for r in records.values()), {c: len(r) for c, r in records.items()}
    ledger = Ledger(data / "ledger.sqlite")
    rows = ledger.chunk_rows(job_id)
    ledger.close()
    assert len(rows) == TASKS and all(row["computations"] == 1 for row in rows)
    return records
