"""Orchestration at scale (issue 24, must show 5): jobs of 10^4 ... 10^7 points whose per-point
work is trivial but real, planned and run by the service, and what its orchestration costs.

The job: a Lyapunov map over F x Omega (square grids, side round(10^(k/2))) at the model's
defaults, each trajectory integrated for one forcing period of transient and one recorded
(``duration`` fixed, ``transient_periods`` 1, ``periods`` 1, ``warmup_periods`` 0, no half-step
check): ~450-800 RK4 steps of the state and two tangent vectors a point, about 10 us of kernel
time, so what the job costs beyond that is the service's. Its chunks are the service's default
(``chunk_points`` not given: at most 1024 points a task) unless ``--chunk-points`` says otherwise.
The server raises its per-job limits for it (``--max-points``, ``--max-result-bytes``); every job is
computed (``fresh``, checked: benchmarks/_harness.py).

Per job it reports:

* ``post_s``: the POST's answer (the request parsed, the job planned, its row written);
  ``running_s``: the ledger's ``started`` - ``created`` (the control thread planned it, wrote its
  template and submitted its first window); ``first_task_s``: the first task's start (its record,
  worker clock) - ``created``; ``plan_s``: :func:`worker.planning.plan` and its task order in this
  process (what the API and the control thread each run once per job);
* ``tasks``; ``ledger_mb``: the SQLite ledger (file and WAL) after the job (cumulative over the
  jobs of the run), ``ledger_delta_mb``: its growth during the job; ``store_mb`` / ``store_files``:
  the job's folder (zarr store and chunk records);
* ``api_rss_mb``: the API process's peak resident memory (psutil, sampled every ``--sample`` s);
  with the embedded cluster (the default) the dask scheduler runs in that process (a
  ``LocalCluster`` keeps its scheduler in the process that starts it), so this is the API and
  the scheduler together; ``--scheduler-process`` runs the scheduler as a process of its own
  (``dask scheduler`` on loopback, two ``rayduff worker`` joining it, the service at
  ``--cluster tcp://...``), and ``scheduler_rss_mb`` is then that process's peak alone;
  ``scheduler_tasks_max``: the most tasks the scheduler held at once (``Scheduler.tasks``,
  asked with ``run_on_scheduler``); ``worker_rss_mb``: the largest worker's peak;
  ``api_cpu_ms_per_task`` (and ``scheduler_cpu_ms_per_task`` with ``--scheduler-process``): the
  CPU time the API process (and the scheduler's) used during the job, per task;
* ``wall_s`` (POST to successful; a job still running at ``--timeout`` is measured on the tasks
  it recorded by then, ``tasks_done`` of ``tasks``, ``points`` theirs, and dismissed), ``points_per_s``, ``wall_per_task_ms`` (wall / tasks),
  ``task_ms_median`` (each task's own run, its record's ``finished - started``),
  ``idle_per_task_ms``: the workers' time not inside a task, per task ((2 x span - the tasks'
  time) / tasks, over the span from the first task's start to the last one's end: what a task
  costs the cluster beyond its own run: the scheduler's and the control thread's round trips);
  ``rate_first_tenth`` / ``rate_last_tenth``: tasks recorded per second in the first and the last
  tenth of the job (the ledger's ``finished``): whether the service slows as the job's recorded
  chunks grow;
* ``status_ms`` / ``list_ms``: ``GET /jobs/{id}`` and ``GET /jobs``, each sampled from a second
  client every ``--poll`` s while the job ran: median and max; ``dismiss_s``: its ``DELETE``
  once measured (the store removed in the request), unless ``--keep``.

Every size, and those of ``--plan-only`` (only planned, for the sizes beyond the ones run), is
planned in this process too: ``plan_s``, tasks, the result's bytes, and ``round_ms``, one round of
the control thread's submission half-way through the job (:func:`planned`), against
``round_ms_before``, the rule before service/task_queue.py. Prints a markdown table, then one JSON line.

What it measured, and what limits the next factor of ten: docs/architecture.md, "Orchestration at
scale".

    python benchmarks/orchestration.py [--sizes 4 5 6 7] [--plan-only 8 9] [--scheduler-process]
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import os
import signal
import sqlite3
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import httpx
import psutil

from _harness import Server, check_computed, free_port, submit

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))
from service.executor import SUBMIT_WINDOW  # noqa: E402  (the repository's own, after the path is set)
from service.ledger import Ledger  # noqa: E402
from service.task_queue import TaskQueue  # noqa: E402
from worker.planning import plan  # noqa: E402
from worker.spec import ScanSpec  # noqa: E402
from worker.template import estimate_bytes  # noqa: E402

#: One forcing period of transient, one recorded, nothing else: the smallest real trajectory.
OPTIONS = {"duration": "fixed", "transient_periods": 1, "periods": 1, "warmup_periods": 0, "check": "none",
           "lle_blocks": 2}
WORKERS = 2
#: Longest the dismissal of a measured job (DELETE /jobs/{id}: its store removed) is waited for:
#: a 10^7-point job's 88 000 files took more than 120 s.
DISMISS_TIMEOUT_S = 1800
TERMINAL = ("successful", "failed", "dismissed")


def inputs(exponent: int, chunk_points: int | None) -> dict:
    side = round(10 ** (exponent / 2))
    options = dict(OPTIONS, **({"chunk_points": chunk_points} if chunk_points else {}))
    return {"axes": {"F": {"start": 0.0, "stop": 3.0, "num": side}, "Omega": {"start": 0.8, "stop": 1.4, "num": side}},
            "options": options}


def planned(request: dict) -> dict:
    """The request planned in this process: the time of :func:`plan` and its task order, the
    tasks, the points and the result's bytes uncompressed; ``round_ms``: one round of the
    control thread's submission half-way through the job (:class:`service.task_queue.TaskQueue`:
    a window's tasks taken and ranked), ``round_ms_before``: the same round by the rule before
    it (every task of the order walked, :func:`round_before`)."""
    spec = ScanSpec.parse("lyapunov", request)
    t0 = time.perf_counter()
    the_plan = plan(spec)
    order = the_plan.order  # computed once per job by the control thread: part of planning
    plan_s = time.perf_counter() - t0
    half = len(order) // 2
    done, live = set(order[:half]), set(order[half:half + SUBMIT_WINDOW // 2])
    queue = TaskQueue(the_plan, done, live)
    for task in queue.take(SUBMIT_WINDOW // 2, live):  # the first round after a start: it passes the done ones
        queue.mark_submitted(task)
    t0 = time.perf_counter()  # a round in the job's course: the next window's tasks
    [queue.rank(t) for t in queue.take(SUBMIT_WINDOW // 2, live)]
    round_ms = 1e3 * (time.perf_counter() - t0)
    t0 = time.perf_counter()
    round_before(the_plan, done, live, SUBMIT_WINDOW // 2)
    return {"points": spec.n_points, "tasks": the_plan.n_tasks, "chunk": list(the_plan.chunks),
            "plan_s": round(plan_s, 3), "result_gb": round(estimate_bytes(spec) / 1e9, 2),
            "round_ms": round(round_ms, 2), "round_ms_before": round(1e3 * (time.perf_counter() - t0), 1),
            **ledger_reads(the_plan.n_tasks)}


def ledger_reads(rows: int) -> dict:
    """A job's status read (:meth:`service.ledger.Ledger.get`) from a ledger holding ``rows`` chunk
    rows of it (each with a record as a task writes it), ms, against the count of those rows that
    the read made before the job's row kept it (``COUNT(*)``, the subquery it had); the ledger's
    bytes a row."""
    job = "f" * 32
    record = json.dumps({"chunk": 0, "finished": 1.7e9, "host": "localhost", "job_id": job, "pid": 12345,
                         "points": 1024, "run": "0" * 32, "started": 1.7e9, "status": "done",
                         "worker": "tcp://127.0.0.1:40000"}, sort_keys=True)
    with tempfile.TemporaryDirectory(prefix="rayduff-ledger-") as folder:
        path = Path(folder) / "ledger.sqlite"
        ledger = Ledger(path)
        ledger.transition(ledger.create(job, "lyapunov", {}, rows).id, "running")
        c = sqlite3.connect(path)
        with c:  # the rows as record_chunk writes them, in one transaction
            c.executemany("INSERT INTO chunks (job_id, chunk, finished, record) VALUES (?, ?, ?, ?)",
                          ((job, i, "2026-01-01T00:00:00.000Z", record) for i in range(rows)))
            c.execute("UPDATE jobs SET chunks_done = ? WHERE id = ?", (rows, job))
        c.execute("PRAGMA wal_checkpoint(TRUNCATE)")
        c.close()
        out = {}
        for name, read in (("get", lambda: ledger.get(job)), ("count", lambda: ledger._read(  # noqa: SLF001
                "SELECT COUNT(*) FROM chunks k WHERE k.job_id = ?", (job,)))):
            read()
            t0 = time.perf_counter()
            for _ in range(10):
                read()
            out[f"ledger_{name}_ms"] = round(1e3 * (time.perf_counter() - t0) / 10, 2)
        out["ledger_bytes_per_row"] = round(ledger_bytes(Path(folder)) / rows)
        ledger.close()
    return out


def round_before(the_plan, done: set[int], live: set[int], room: int) -> list[tuple[int, int]]:
    """A round of submission as service/executor.py made it before its TaskQueue: the tasks to
    submit and their ranks, from the whole order (``done`` read from the ledger each round)."""
    pending = [i for i in the_plan.order if i not in done and i not in live]
    missing = [i for i in pending if the_plan.is_check(i) or all(k in done for k in the_plan.depends_on(i))][:room]
    position = {i: n for n, i in enumerate(i for i in the_plan.order if i not in done)}
    return [(i, position[i]) for i in missing]


def _ts(iso: str) -> float:
    return dt.datetime.fromisoformat(iso.replace("Z", "+00:00")).timestamp()


def _mb(n: float) -> float:
    return round(n / 2**20, 1)


def folder_size(path: Path) -> tuple[int, int]:
    """Bytes (allocated on disk) and files under ``path``."""
    size = files = 0
    for root, _, names in os.walk(path):
        for name in names:
            try:
                size += os.stat(os.path.join(root, name)).st_blocks * 512
                files += 1
            except FileNotFoundError:
                pass
    return size, files


def ledger_bytes(data: Path) -> int:
    return sum(p.stat().st_size for p in data.glob("ledger.sqlite*") if p.is_file())


def chunk_rows(data: Path, job: str) -> list[tuple[float, dict]]:
    """(ledger time recorded, the task's record) of each chunk row of ``job``, read-only."""
    with sqlite3.connect(f"file:{data / 'ledger.sqlite'}?mode=ro", uri=True) as c:
        rows = c.execute("SELECT finished, record FROM chunks WHERE job_id = ?", (job,)).fetchall()
    return [(_ts(finished), json.loads(record or "{}")) for finished, record in rows]


class Sampler(threading.Thread):
    """Peak RSS of the API process, of a separate scheduler process and of the workers, and the
    scheduler's task count, every ``every`` seconds until :meth:`stop`."""

    def __init__(self, api: psutil.Process, scheduler: psutil.Process | None, workers, dask_client, every: float):
        super().__init__(daemon=True)
        self.api, self.scheduler, self.workers, self.dask, self.every = api, scheduler, workers, dask_client, every
        self.peak = {"api": 0, "scheduler": 0, "worker": 0, "scheduler_tasks": 0}
        self._halt = threading.Event()

    def _rss(self, proc: psutil.Process) -> int:
        try:
            return proc.memory_info().rss
        except psutil.NoSuchProcess:
            return 0

    def run(self) -> None:
        while not self._halt.is_set():
            self.peak["api"] = max(self.peak["api"], self._rss(self.api))
            if self.scheduler is not None:
                self.peak["scheduler"] = max(self.peak["scheduler"], self._rss(self.scheduler))
            for proc in self.workers:
                self.peak["worker"] = max(self.peak["worker"], self._rss(proc))
            try:
                n = self.dask.run_on_scheduler(lambda dask_scheduler: len(dask_scheduler.tasks))
                self.peak["scheduler_tasks"] = max(self.peak["scheduler_tasks"], n)
            except Exception:  # noqa: BLE001  (a missed sample; the next one counts)
                pass
            self._halt.wait(self.every)

    def stop(self) -> dict:
        self._halt.set()
        self.join()
        return self.peak


class Poller(threading.Thread):
    """``GET /jobs/{id}`` and ``GET /jobs`` in turn every ``every`` seconds: their latencies."""

    def __init__(self, url: str, job: str, every: float):
        super().__init__(daemon=True)
        self.url, self.job, self.every = url, job, every
        self.times: dict[str, list[float]] = {"status": [], "list": []}
        self._halt = threading.Event()

    def run(self) -> None:
        with httpx.Client(base_url=self.url, timeout=60) as c:
            while not self._halt.is_set():
                for name, path in (("status", f"/jobs/{self.job}"), ("list", "/jobs")):
                    t0 = time.perf_counter()
                    c.get(path).raise_for_status()
                    self.times[name].append(time.perf_counter() - t0)
                self._halt.wait(self.every)

    def stop(self) -> dict:
        self._halt.set()
        self.join()
        return {name: (round(1e3 * statistics.median(v), 1), round(1e3 * max(v), 1)) if v else (None, None)
                for name, v in self.times.items()}


def _rate(times: list[float], lo: float, hi: float) -> float:
    """Tasks recorded per second between the fractions ``lo`` and ``hi`` of the job's records."""
    n = len(times)
    a, b = int(lo * (n - 1)), int(hi * (n - 1))
    span = times[b] - times[a]
    return round((b - a) / span, 1) if span > 0 else float("nan")


def run_job(srv: Server, dask_client, scheduler: psutil.Process | None, request: dict, args) -> dict:
    api = psutil.Process(srv.proc.pid)
    # the worker processes, as dask knows them (embedded: children of the API process, beside its
    # template helper; with --scheduler-process: each a child of its nanny)
    workers = [psutil.Process(pid) for pid in dask_client.run(os.getpid).values()]
    ledger_before = ledger_bytes(srv.data)
    cpu = [_cpu(p) for p in (api, scheduler)]
    sampler = Sampler(api, scheduler, workers, dask_client, args.sample)
    sampler.start()
    with httpx.Client(base_url=srv.url, timeout=60) as c:
        t0 = time.perf_counter()
        job = submit(c, "lyapunov", request)
        post_s = time.perf_counter() - t0
        poller = Poller(srv.url, job, args.poll)
        poller.start()
        deadline = time.monotonic() + args.timeout
        info = {}
        while time.monotonic() < deadline:  # held by the server until the job ends (20 s at a time)
            left = max(1, min(20, int(deadline - time.monotonic())))
            info = c.get(f"/jobs/{job}", params={"wait": left}).json()
            if info["status"] in TERMINAL:
                break
        wall = time.perf_counter() - t0
        latency = poller.stop()
        peak = sampler.stop()
        cpu = [_cpu(p) - c for p, c in zip((api, scheduler), cpu)]
        if info.get("status") not in ("successful", "running"):
            c.delete(f"/jobs/{job}")
            raise RuntimeError(f"job {job} ended {info.get('status')} in {wall:.0f} s: {info.get('message')}")
        check_computed(info)
    # a job still running at --timeout is measured on the tasks it recorded, then dismissed
    rows = chunk_rows(srv.data, job)
    recorded = sorted(t for t, _ in rows)
    records = [r for _, r in rows]
    starts = [r["started"] for r in records]
    ends = [r["finished"] for r in records]
    busy = sum(e - s for s, e in zip(starts, ends))
    span = max(ends) - min(starts)
    store, files = folder_size(srv.data / "jobs" / job)
    created = _ts(info["created"])
    n = len(rows)  # the tasks done (all of them unless the job ran past --timeout)
    points = sum(r["points"] for r in records)
    out = {
        "points": points, "tasks": info["chunks"], "complete": info["status"] == "successful", "tasks_done": n,
        "post_s": round(post_s, 3),
        "running_s": round(_ts(info["started"]) - created, 3), "first_task_s": round(min(starts) - created, 3),
        "ledger_mb": _mb(ledger_bytes(srv.data)), "ledger_delta_mb": _mb(ledger_bytes(srv.data) - ledger_before),
        "store_mb": _mb(store), "store_files": files,
        "api_rss_mb": _mb(peak["api"]), "scheduler_rss_mb": _mb(peak["scheduler"]) if scheduler else None,
        "scheduler_tasks_max": peak["scheduler_tasks"], "worker_rss_mb": _mb(peak["worker"]),
        "api_cpu_ms_per_task": round(1e3 * cpu[0] / n, 1),
        "scheduler_cpu_ms_per_task": round(1e3 * cpu[1] / n, 1) if scheduler else None,
        "wall_s": round(wall, 1), "points_per_s": round(points / wall),
        "wall_per_task_ms": round(1e3 * wall / n, 1),
        "task_ms_median": round(1e3 * statistics.median(e - s for s, e in zip(starts, ends)), 1),
        "idle_per_task_ms": round(1e3 * (WORKERS * span - busy) / n, 1),
        "rate_first_tenth": _rate(recorded, 0.0, 0.1), "rate_last_tenth": _rate(recorded, 0.9, 1.0),
        "status_ms": latency["status"], "list_ms": latency["list"],
    }
    if args.dismiss or not out["complete"]:  # its store removed, so the next size has the disk
        t0 = time.perf_counter()
        with httpx.Client(base_url=srv.url, timeout=DISMISS_TIMEOUT_S) as c:
            c.delete(f"/jobs/{job}").raise_for_status()
        out["dismiss_s"] = round(time.perf_counter() - t0, 1)
    return out


def _cpu(proc: psutil.Process | None) -> float:
    """CPU seconds ``proc`` has used (user and system; 0 for None)."""
    if proc is None:
        return 0.0
    t = proc.cpu_times()
    return t.user + t.system


class SchedulerProcess:
    """``dask scheduler`` on loopback in a process of its own, and (:meth:`add_workers`) two
    ``rayduff worker`` joining it once the service has published its code hash there."""

    #: the embedded cluster's dask settings (service/dask_settings.py), given to these processes
    ENV = {"DASK_DISTRIBUTED__SCHEDULER__WORKER_SATURATION": "1.0", "DASK_DISTRIBUTED__WORKER__PROFILE__ENABLED": "False",
           "DASK_DISTRIBUTED__ADMIN__TICK__INTERVAL": "1s", "DASK_DISTRIBUTED__ADMIN__SYSTEM_MONITOR__INTERVAL": "5s",
           "DASK_DISTRIBUTED__WORKER__MEMORY__MONITOR_INTERVAL": "1s"}

    def __init__(self):
        self.address = f"tcp://127.0.0.1:{free_port()}"
        env = {**os.environ, **self.ENV}
        port = self.address.rsplit(":", 1)[1]
        self.procs = [subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1",
                                        "--port", port, "--no-dashboard"], cwd=REPO, env=env, stdout=subprocess.DEVNULL,
                                       stderr=subprocess.DEVNULL, stdin=subprocess.DEVNULL, start_new_session=True)]
        self.env = env

    def add_workers(self, dask_client, n: int) -> None:
        deadline = time.monotonic() + 300
        while dask_client.get_metadata("rayduff-code-hash", default=None) is None:
            if time.monotonic() > deadline:
                raise TimeoutError("the service did not connect to the scheduler")
            time.sleep(0.5)
        for _ in range(n):
            self.procs.append(subprocess.Popen(
                [sys.executable, "-m", "rayduff.cli", "worker", self.address, "--host", "127.0.0.1"], cwd=REPO,
                env=self.env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, stdin=subprocess.DEVNULL,
                start_new_session=True))

    def stop(self) -> None:
        for proc in reversed(self.procs):
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGTERM)
                try:
                    proc.wait(timeout=30)
                except subprocess.TimeoutExpired:
                    os.killpg(proc.pid, signal.SIGKILL)


def table(rows: list[dict]) -> str:
    cols = [("points", "points"), ("tasks", "tasks"), ("tasks_done", "tasks done"), ("plan_s", "plan s"), ("round_ms", "round ms"),
            ("round_ms_before", "round ms before"), ("post_s", "POST s"), ("running_s", "to running s"),
            ("first_task_s", "to 1st task s"), ("ledger_delta_mb", "ledger +MB"), ("ledger_mb", "ledger MB"),
            ("store_mb", "store MB"), ("api_rss_mb", "API RSS MB"), ("scheduler_rss_mb", "sched RSS MB"),
            ("scheduler_tasks_max", "sched tasks max"),
            ("api_cpu_ms_per_task", "API CPU ms/task"), ("scheduler_cpu_ms_per_task", "sched CPU ms/task"), ("worker_rss_mb", "worker RSS MB"), ("wall_s", "wall s"),
            ("points_per_s", "points/s"), ("wall_per_task_ms", "wall/task ms"), ("task_ms_median", "task ms (median)"),
            ("idle_per_task_ms", "idle/task ms"), ("rate_first_tenth", "tasks/s first 10%"),
            ("rate_last_tenth", "tasks/s last 10%"), ("status_ms", "GET /jobs/{id} ms med/max"),
            ("list_ms", "GET /jobs ms med/max"), ("dismiss_s", "DELETE s")]

    def cell(v):
        if isinstance(v, (list, tuple)):
            return "/".join(str(x) for x in v)
        return "-" if v is None else str(v)

    lines = ["| " + " | ".join(h for _, h in cols) + " |", "|" + "---|" * len(cols)]
    lines += ["| " + " | ".join(cell(r.get(k)) for k, _ in cols) + " |" for r in rows]
    return "\n".join(lines)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", type=int, nargs="+", default=[4, 5, 6, 7], help="powers of ten of the points run")
    ap.add_argument("--plan-only", type=int, nargs="*", default=[8, 9], help="powers of ten only planned, here")
    ap.add_argument("--chunk-points", type=int, default=None, help="points per task (default: the service's)")
    ap.add_argument("--scheduler-process", action="store_true", help="the dask scheduler as a process of its own")
    ap.add_argument("--sample", type=float, default=0.5, help="seconds between memory samples")
    ap.add_argument("--poll", type=float, default=0.5, help="seconds between status / job-list requests")
    ap.add_argument("--timeout", type=float, default=3600, help="longest one job may run, seconds")
    ap.add_argument("--keep", action="store_true", help="keep each job (default: dismissed once measured)")
    args = ap.parse_args()
    args.dismiss = not args.keep
    largest = max(args.sizes)
    limits = ["--max-points", str(10**largest * 2), "--max-result-bytes", str(2**40),
              "--max-job-periods", str(10**15), "--max-user-periods", str(10**15)]
    sched = SchedulerProcess() if args.scheduler_process else None
    rows = []
    from distributed import Client  # deferred: the import is seconds, not needed for --help

    try:
        if sched is not None:
            dask_client = Client(sched.address, timeout="60s", set_as_default=False)
            box: dict = {}
            starter = threading.Thread(target=lambda: box.update(srv=Server(WORKERS, limits + ["--cluster", sched.address])))
            starter.start()
            sched.add_workers(dask_client, WORKERS)
            starter.join()
            srv = box["srv"]
            scheduler = psutil.Process(sched.procs[0].pid)
        else:
            srv = Server(WORKERS, limits)
            address = httpx.get(srv.url + "/health", timeout=30).json()["scheduler"]
            dask_client = Client(address, timeout="60s", set_as_default=False)
            scheduler = None
        with srv:
            # a small job first: every worker has its kernels and its first task behind it
            run_job(srv, dask_client, scheduler, inputs(3, None), args)
            for k in args.sizes:
                row = {"size": f"1e{k}", **run_job(srv, dask_client, scheduler, inputs(k, args.chunk_points), args)}
                rows.append(row)
                print(json.dumps(row), file=sys.stderr, flush=True)
            dask_client.close()  # before the scheduler goes
    finally:
        if sched is not None:
            sched.stop()
    only = [{"size": f"1e{k}", **planned(inputs(k, args.chunk_points))} for k in args.plan_only]
    for row in rows:
        here = planned(inputs(int(row["size"][2:]), args.chunk_points))
        row.update(plan_s=here["plan_s"], round_ms=here["round_ms"], round_ms_before=here["round_ms_before"])
    print(table(rows))
    if only:
        print()
        print("| planned only | points | tasks | chunk | plan s | result GB (uncompressed) | round ms | round ms before "
              "| status read ms | its count before ms | ledger B/row |\n|---|---|---|---|---|---|---|---|---|---|---|")
        for r in only:
            print(f"| {r['size']} | {r['points']} | {r['tasks']} | {r['chunk']} | {r['plan_s']} | {r['result_gb']} "
                  f"| {r['round_ms']} | {r['round_ms_before']} | {r['ledger_get_ms']} | {r['ledger_count_ms']} "
                  f"| {r['ledger_bytes_per_row']} |")
    print(json.dumps({"scheduler": "process" if sched else "embedded (in the API process)",
                      "chunk_points": args.chunk_points or "default", "options": OPTIONS, "runs": rows,
                      "planned_only": only, "loadavg": [round(x, 2) for x in os.getloadavg()]}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
