"""What keeps the API answering while the cluster is saturated (benchmarks/load.py times it):

* the dask workers run at the niceness ``--worker-nice`` says (every thread of each worker
  process; the API process itself untouched), and ``0`` leaves them alone;
* jobs share the cluster round-robin: a one-chunk job submitted after a many-chunk job
  finishes while that one still runs (dask alone ran them first come, first served);
* templates are written by a helper process (at the workers' niceness): the same files as
  in-process, errors come back as raised, a killed helper is replaced, and the helper
  leaves with the service;
* a large job's tasks are submitted a window at a time.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from conftest import REPO, submit, wait_job
from service.config import Settings
from service.executor import task_priority
from service.template_writer import TemplateWriter, write_template
from worker.spec import ScanSpec
from worker.template import build_template

pytestmark = pytest.mark.timeout(240)

SMALL = {"axes": {"F": {"values": [0.5, 1.0]}}, "options": {"transient_periods": 20, "periods": 30}}
# 64 chunks of 16 points x 1600 periods (fixed windows: adaptive ones end settled orbits early):
# far longer on one worker than a one-chunk job takes
MANY = {"axes": {"F": {"start": 0.0, "stop": 2.0, "num": 256}, "alpha": {"start": 0.1, "stop": 0.4, "num": 4}},
        "options": {"chunk_points": 16, "transient_periods": 800, "periods": 800, "duration": "fixed"}}


def thread_nices(pid: int) -> dict[int, int]:
    """Thread id → niceness, from /proc (field 19 of each task's stat)."""
    out = {}
    for tid in os.listdir(f"/proc/{pid}/task"):
        try:
            stat = Path(f"/proc/{pid}/task/{tid}/stat").read_text()
        except OSError:
            continue
        out[int(tid)] = int(stat.rsplit(")", 1)[1].split()[16])
    return out


def worker_pids(server) -> list[int]:
    """The dask worker processes of a `rayduff serve`: its descendants listening on the ports
    /health names (the template helper and multiprocessing's resource tracker listen on none)."""
    import httpx
    import psutil

    ports = {int(a.rsplit(":", 1)[1]) for a in httpx.get(f"{server.url}/health").json()["worker_addresses"]}
    out = []
    for child in psutil.Process(server.proc.pid).children(recursive=True):
        try:
            listening = {c.laddr.port for c in child.net_connections(kind="tcp") if c.status == psutil.CONN_LISTEN}
        except psutil.Error:
            continue
        if listening & ports:
            out.append(child.pid)
    return out


def test_worker_nice_setting():
    assert Settings.from_env({}).worker_nice == 10
    assert Settings.from_env({"RAYDUFF_WORKER_NICE": "0"}).worker_nice == 0
    assert Settings.from_env({"RAYDUFF_WORKER_NICE": "3"}, worker_nice=19).worker_nice == 19
    for bad in (-1, 20):
        with pytest.raises(ValueError, match="worker_nice"):
            Settings.from_env({}, worker_nice=bad)


def test_lower_priority_reaches_every_thread():
    code = (
        "import os, threading, json, time\n"
        "from service.worker_plugins import lower_priority\n"
        "ev = threading.Event()\n"
        "t = threading.Thread(target=ev.wait); t.start()\n"  # a thread that exists before
        "before = os.getpriority(os.PRIO_PROCESS, 0)\n"
        "now = lower_priority(before + 5)\n"
        "again = lower_priority(before + 2)\n"  # never lowered back
        "later = []\n"
        "u = threading.Thread(target=lambda: later.append(os.getpriority(os.PRIO_PROCESS, 0))); u.start(); u.join()\n"
        "print(json.dumps({'pid': os.getpid(), 'before': before, 'now': now, 'again': again, 'later': later[0]}), flush=True)\n"
        "time.sleep(2); ev.set()\n"
    )
    proc = subprocess.Popen([sys.executable, "-c", code], cwd=REPO, stdout=subprocess.PIPE, text=True)
    try:
        info = json.loads(proc.stdout.readline())
        nices = thread_nices(info["pid"])
    finally:
        proc.wait(timeout=30)
    want = min(19, info["before"] + 5)
    assert info["now"] == info["again"] == info["later"] == want, info
    assert len(nices) >= 2 and set(nices.values()) == {want}, nices


def test_task_priority_orders_ranks():
    assert task_priority(0) > task_priority(1) > task_priority(50)


def test_workers_niced_and_jobs_share_the_cluster(server_factory):
    server = server_factory(workers=1, args=["--worker-nice", "7"])
    api_nice = os.getpriority(os.PRIO_PROCESS, server.proc.pid)
    assert api_nice == os.getpriority(os.PRIO_PROCESS, 0)  # the API process is left as it was
    workers = worker_pids(server)
    assert len(workers) == 1, workers
    deadline = time.monotonic() + 30
    while set(thread_nices(workers[0]).values()) != {max(7, api_nice)} and time.monotonic() < deadline:
        time.sleep(0.2)  # the plugin runs once the worker has registered
    assert set(thread_nices(workers[0]).values()) == {max(7, api_nice)}, thread_nices(workers[0])

    many = submit(server.url, "lyapunov", MANY)
    wait_job(server.url, many, until=("running",), timeout=60)
    small = submit(server.url, "lyapunov", SMALL)
    info = wait_job(server.url, small, timeout=120)
    assert info["status"] == "successful", info
    big = wait_job(server.url, many, until=("running", "successful"), timeout=10)
    # it waited for a chunk or two of the large job, not for most of it (on 2 cores: ~6 of 66
    # chunks were done; first come, first served: ~45)
    assert big["status"] == "running" and big["chunksDone"] <= big["chunks"] // 3, big
    import httpx

    assert httpx.delete(f"{server.url}/jobs/{many}").json()["status"] == "dismissed"


def test_worker_nice_zero_leaves_workers_alone(server_factory):
    server = server_factory(workers=1, args=["--worker-nice", "0"])
    api_nice = os.getpriority(os.PRIO_PROCESS, server.proc.pid)
    (worker,) = worker_pids(server)
    time.sleep(1.0)
    assert set(thread_nices(worker).values()) == {api_nice}


def _template_args(root, job_id="0" * 32):
    spec = ScanSpec.parse("lyapunov", SMALL)
    return (str(root), {}, job_id, spec.to_json(), "2026-01-01T00:00:00Z")


def _files(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


def test_template_writer_same_files_errors_and_a_new_helper(tmp_path):
    nice = min(19, os.getpriority(os.PRIO_PROCESS, 0) + 3)
    writer = TemplateWriter(nice)
    writer.start()
    try:
        writer.write(*_template_args(tmp_path / "helper"))
        write_template(*_template_args(tmp_path / "here"))
        helper, here = _files(tmp_path / "helper"), _files(tmp_path / "here")
        assert helper and helper == here

        blocker = tmp_path / "file"
        blocker.write_text("not a folder\n")
        with pytest.raises(OSError) as err:  # raised in the helper, as it was raised there
            writer.write(*_template_args(blocker / "jobs"))
        assert type(err.value).__name__.endswith("Error")

        pids = list(writer._pool._processes)  # noqa: SLF001  (the helper, to kill it)
        assert len(pids) == 1 and pids[0] != os.getpid()
        assert set(thread_nices(pids[0]).values()) == {nice}  # below the API, with the workers
        os.kill(pids[0], signal.SIGKILL)
        time.sleep(0.5)
        writer.write(*_template_args(tmp_path / "after", "1" * 32))  # a new helper took over
        assert (tmp_path / "after" / ("1" * 32) / "result.zarr" / "zarr.json").is_file()
        assert list(writer._pool._processes) != pids  # noqa: SLF001
    finally:
        writer.stop()


def test_template_helper_leaves_with_the_service(tmp_path):
    code = (
        "import os, sys, time\n"
        "from service.template_writer import TemplateWriter\n"
        "w = TemplateWriter(); w.start()\n"
        "w._pool.submit(int).result(timeout=60)\n"
        "print(list(w._pool._processes)[0], flush=True)\n"
        "os._exit(0)\n"  # killed, as it were: no shutdown of the pool
    )
    out = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, timeout=120)
    helper = int(out.stdout.split()[0])
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline:
        try:
            os.kill(helper, 0)
        except ProcessLookupError:
            return
        time.sleep(0.2)
    os.kill(helper, signal.SIGKILL)
    pytest.fail("the template helper outlived the service")


class _FakeFuture:
    def __init__(self, key, priority):
        self.key, self.priority, self.status = key, priority, "pending"
        self.callbacks = []

    def add_done_callback(self, fn):
        self.callbacks.append(fn)

    def result(self):
        job_id, chunk = self.key.rsplit("-", 1)
        return {"job_id": job_id, "chunk": int(chunk), "status": "done", "run": self.key}

    def release(self):
        pass


class _FakeClient:
    """Records submissions; gathers what it is asked for (the fakes' records)."""

    status = "running"

    def __init__(self):
        self.submitted: list[_FakeFuture] = []

    def submit(self, fn, task, *after, key, pure, retries, priority):
        fut = _FakeFuture(key, priority)
        self.submitted.append(fut)
        return fut

    def gather(self, futures, errors):
        return {k: f.result() for k, f in futures.items()}

    def nthreads(self, callback_timeout=None):
        return {"tcp://127.0.0.1:1": 1, "tcp://127.0.0.1:2": 1}

    def cancel(self, futures):
        pass


def test_a_large_job_is_submitted_a_window_at_a_time(tmp_path):
    from service.executor import SUBMIT_WINDOW, Executor
    from service.ledger import Ledger
    from worker.planning import plan

    settings = Settings.from_env({}, data_dir=str(tmp_path))
    ledger = Ledger(settings.ledger_path)
    ex = Executor(settings, ledger)
    ex.client = _FakeClient()
    spec = ScanSpec.parse("lyapunov", {"axes": {"F": {"start": 0.0, "stop": 1.0, "num": 300}},
                                       "options": {"chunk_points": 1, "check": "none"}})
    the_plan = plan(spec)
    assert the_plan.n_tasks == 300 > SUBMIT_WINDOW
    job_id = "a" * 32
    ledger.create(job_id, "lyapunov", spec.to_json(), the_plan.n_tasks)
    ledger.transition(job_id, "running")
    ex.store(job_id).write_template(build_template(spec, job_id))  # what starting the job writes first

    ex._submit(job_id, spec, the_plan)  # noqa: SLF001
    first = list(ex.client.submitted)
    assert len(first) == SUBMIT_WINDOW  # not all 300 at once
    assert [f.priority for f in first] == [task_priority(r) for r in range(SUBMIT_WINDOW)]

    for f in first[:10]:  # ten finish: ten more go out, ranked after the ones still out
        f.status = "finished"
    ex._tasks_done(first[:10])  # noqa: SLF001
    more = ex.client.submitted[SUBMIT_WINDOW:]
    assert len(more) == 10 and [f.priority for f in more] == [task_priority(r) for r in range(118, 128)]
    assert len(ledger.chunks_done(job_id)) == 10

    while ledger.get(job_id).status == "running":  # the rest, as they finish
        out = [f for f in ex.client.submitted if f.status == "pending"]
        assert 0 < len(out) <= SUBMIT_WINDOW
        for f in out:
            f.status = "finished"
        ex._tasks_done(out)  # noqa: SLF001
    assert ledger.get(job_id).status == "successful"
    assert sorted(f.key for f in ex.client.submitted) == sorted(f"{job_id}-{i}" for i in range(300))


def test_a_chunk_task_is_submitted_only_after_its_check_tasks_are_done(tmp_path):
    """No dask dependencies: a chunk task goes to the scheduler once the ledger records every
    check task of its points done, so the scheduler can hand it to whichever worker is free."""
    from service.executor import Executor
    from service.ledger import Ledger
    from worker.planning import plan

    settings = Settings.from_env({}, data_dir=str(tmp_path))
    ledger = Ledger(settings.ledger_path)
    ex = Executor(settings, ledger)
    ex.client = _FakeClient()
    spec = ScanSpec.parse("lyapunov", {"axes": {"F": {"start": 0, "stop": 3, "num": 64},
                                                "Omega": {"start": 0.8, "stop": 1.4, "num": 24}},
                                       "options": {"check_fraction": 0.2}})
    the_plan = plan(spec)
    assert the_plan.checks and all(the_plan.checks_of(c) for c in range(the_plan.n_chunks))
    job_id = "b" * 32
    ledger.create(job_id, "lyapunov", spec.to_json(), the_plan.n_tasks)
    ledger.transition(job_id, "running")
    ex.store(job_id).write_template(build_template(spec, job_id))  # what starting the job writes first

    ex._submit(job_id, spec, the_plan)  # noqa: SLF001
    finished: set[int] = set()
    seen = 0
    while ledger.get(job_id).status == "running":
        new = ex.client.submitted[seen:]
        seen = len(ex.client.submitted)
        for f in new:  # each submission: a check task, or a chunk whose checks all finished
            task = int(f.key.rsplit("-", 1)[1])
            assert the_plan.is_check(task) or set(the_plan.checks_of(task)) <= finished, task
        out = [f for f in ex.client.submitted if f.status == "pending"]
        assert out, "nothing running and the job not done"
        f = out[0]  # one at a time, in submission order
        f.status = "finished"
        finished.add(int(f.key.rsplit("-", 1)[1]))
        ex._tasks_done([f])  # noqa: SLF001
    assert ledger.get(job_id).status == "successful"
    assert sorted(int(f.key.rsplit("-", 1)[1]) for f in ex.client.submitted) == list(range(the_plan.n_tasks))


def test_check_tasks_start_while_the_template_is_written(tmp_path):
    """A fresh job's check tasks (which need no template) are submitted before its template is
    written; no chunk task is submitted until the template is there."""
    from service.executor import Executor
    from service.ledger import Ledger
    from worker.planning import plan

    settings = Settings.from_env({}, data_dir=str(tmp_path))
    ledger = Ledger(settings.ledger_path)
    ex = Executor(settings, ledger)
    ex.client = _FakeClient()
    seen_at_write = []

    class _Templates:
        def write(self, *args):
            seen_at_write.append([int(f.key.rsplit("-", 1)[1]) for f in ex.client.submitted])
            write_template(*args)

    ex._templates = _Templates()  # noqa: SLF001
    spec = ScanSpec.parse("lyapunov", {"axes": {"F": {"start": 0, "stop": 3, "num": 64},
                                                "Omega": {"start": 0.8, "stop": 1.4, "num": 24}},
                                       "options": {"check_fraction": 0.2}})
    the_plan = plan(spec)
    job_id = "c" * 32
    ledger.create(job_id, "lyapunov", spec.to_json(), the_plan.n_tasks)
    ex._start_job(job_id)  # noqa: SLF001
    assert len(seen_at_write) == 1
    assert sorted(seen_at_write[0]) == list(range(the_plan.n_chunks, the_plan.n_tasks))  # every check task, no chunk
    assert ex.store(job_id).has_template() and ledger.get(job_id).status == "running"
