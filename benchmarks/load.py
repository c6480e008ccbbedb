"""API responsiveness under load: 200 small jobs from 20 concurrent clients while a large job
saturates the cluster. Loopback only, bounded in count (--jobs submissions and one large job)
and time (--deadline; the large job is dismissed at the end, finished or not).

Prints one JSON line: completions and errors; the latency of status requests
(GET /jobs/{id}, each client polls every --poll seconds) p50 / p90 / p99 / max, target
p99 < 100 ms, and p99 over the first 10 s (while the large job's tasks are submitted) and
after; the latency of submissions; the small jobs' turnaround and its two parts as the
ledger timed them (queued: created -> running; computing: running -> finished); and whether
the large job was still running when the last small job finished. If it was not, the
cluster was idle for part of the measurement and the figures flatter the service:
``large_job_running_at_end`` is false and a warning goes to stderr; give --large-omega more.
The load average before and after tells whether something else shared the machine.

Every job is computed: the small jobs are one request repeated, which the result cache would
otherwise serve at once from the first one's result after it succeeded (no worker time, a
turnaround of one request). benchmarks/_harness.py's :func:`submit` asks for ``fresh`` and raises
:class:`ServedFromCache` for a job created from a stored result, and each small job's last
statusInfo is checked too; a job served from the cache ends the run with that error (after the
large job is dismissed), not as one more counted error.

    python benchmarks/load.py [--jobs 200 --clients 20 --deadline 600] [--server-arg=--worker-nice=0]
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import os
import sys
import threading
import time

import httpx
import numpy as np

from _harness import TERMINAL, ServedFromCache, Server, check_computed, submit

SMALL = {"params": {"x0": 0.5, "v0": 0.0}, "axes": {"F": {"start": 0.1, "stop": 0.5, "num": 4}},
         "options": {"transient_periods": 5, "periods": 10}}

#: The large job is 64 x LARGE_OMEGA points of 600 periods, in chunks of 256 points (given, so
#: the load is the same as when that was the default: ~0.35 s tasks). Sized to
#: outlast the small jobs with a wide margin: at 1024 Omega points (256 chunks) it was 40-65 %
#: done when the last small job finished (kernels of Dec 2026, 2 cores), and the kernels are
#: getting faster; more chunks only cost their submission (the rest is dismissed at the end).
LARGE_OMEGA = 4096


def large(omega_points: int) -> dict:
    return {"params": {"x0": 0.5, "v0": 0.0},
            "axes": {"F": {"start": 0, "stop": 3, "num": 64}, "Omega": {"start": 0.8, "stop": 1.4, "num": omega_points}},
            "options": {"transient_periods": 300, "periods": 300, "chunk_points": 256}}


def pct(values: list[float], q: float, scale: float = 1e3) -> float | None:
    return round(float(np.percentile(np.asarray(values) * scale, q)), 2) if values else None


def _t(stamp: str | None) -> float | None:
    return dt.datetime.fromisoformat(stamp.replace("Z", "+00:00")).timestamp() if stamp else None


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--jobs", type=int, default=200)
    ap.add_argument("--clients", type=int, default=20)
    ap.add_argument("--deadline", type=float, default=600.0)
    ap.add_argument("--poll", type=float, default=0.05, help="seconds between a client's status requests")
    ap.add_argument("--large-omega", type=int, default=LARGE_OMEGA, help="Omega points of the large job (x 64 F points)")
    ap.add_argument("--server-arg", action="append", default=[], help="extra `rayduff serve` argument (repeatable)")
    args = ap.parse_args()
    status_lat: list[float] = []
    status_at: list[float] = []  # perf_counter() when each status request was sent
    submit_lat: list[float] = []
    turnaround: list[float] = []
    queued: list[float] = []
    computing: list[float] = []
    errors: list[str] = []
    served: list[ServedFromCache] = []  # jobs served from the result cache: the run is void
    done = [0]
    lock = threading.Lock()
    counter = iter(range(args.jobs))
    stop_at = time.monotonic() + args.deadline
    big_seen: dict = {"finished_at": None}
    clients_done = threading.Event()
    load_before = os.getloadavg()

    with Server(2, ["--max-queued-jobs", str(args.jobs + 10), *args.server_arg]) as srv:
        with httpx.Client(base_url=srv.url, timeout=30) as c:
            big = submit(c, "lyapunov", large(args.large_omega))
            big_chunks = c.get(f"/jobs/{big}").json().get("chunks")

        def watch_big():  # twice a second; its requests are not counted
            with httpx.Client(base_url=srv.url, timeout=30) as c:
                while not clients_done.is_set() and big_seen["finished_at"] is None:
                    try:
                        if c.get(f"/jobs/{big}").json().get("status") in TERMINAL:
                            big_seen["finished_at"] = time.monotonic()
                    except (httpx.HTTPError, ValueError):
                        pass
                    clients_done.wait(0.5)

        def client_loop():
            with httpx.Client(base_url=srv.url, timeout=30) as c:
                while time.monotonic() < stop_at:
                    with lock:
                        n = next(counter, None)
                    if n is None:
                        return
                    try:
                        t_submit = time.perf_counter()
                        job = submit(c, "lyapunov", SMALL)
                        with lock:
                            submit_lat.append(time.perf_counter() - t_submit)
                        while time.monotonic() < stop_at:
                            t0 = time.perf_counter()
                            r = c.get(f"/jobs/{job}")
                            dt_ = time.perf_counter() - t0
                            with lock:
                                status_lat.append(dt_)
                                status_at.append(t0)
                            r.raise_for_status()
                            info = r.json()
                            status = info["status"]
                            if status in TERMINAL:
                                check_computed(info)
                                with lock:
                                    if status == "successful":
                                        done[0] += 1
                                        turnaround.append(time.perf_counter() - t_submit)
                                        created, started, finished = (_t(info.get(k)) for k in ("created", "started", "finished"))
                                        if created and started and finished:
                                            queued.append(started - created)
                                            computing.append(finished - started)
                                    else:
                                        errors.append(f"{job}: {status}")
                                break
                            time.sleep(args.poll)
                        else:
                            with lock:
                                errors.append(f"{job}: not finished by the deadline")
                    except ServedFromCache as exc:  # not an error of the service's: the measurement's
                        with lock:
                            served.append(exc)
                        return
                    except Exception as exc:  # noqa: BLE001 - counted and reported
                        with lock:
                            errors.append(repr(exc))

        t0 = time.monotonic()
        t0_perf = time.perf_counter()
        watcher = threading.Thread(target=watch_big, daemon=True)
        watcher.start()
        threads = [threading.Thread(target=client_loop) for _ in range(args.clients)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        t_last = time.monotonic()
        clients_done.set()
        watcher.join()
        wall = t_last - t0
        with httpx.Client(base_url=srv.url, timeout=30) as c:
            big_status = c.get(f"/jobs/{big}").json()
            c.delete(f"/jobs/{big}")
    if served:
        raise ServedFromCache(f"{len(served)} small jobs were served from the result cache; the first: {served[0]}")
    early = [x for x, at in zip(status_lat, status_at) if at - t0_perf < 10.0]
    later = [x for x, at in zip(status_lat, status_at) if at - t0_perf >= 10.0]
    finished_at = big_seen["finished_at"]
    running_at_end = big_status.get("status") == "running" and finished_at is None
    print(json.dumps({
        "jobs": args.jobs, "clients": args.clients, "completed": done[0], "errors": len(errors),
        "first_errors": errors[:3], "wall_s": round(wall, 1), "server_args": args.server_arg,
        "status_requests": len(status_lat),
        "status_p50_ms": pct(status_lat, 50), "status_p90_ms": pct(status_lat, 90),
        "status_p99_ms": pct(status_lat, 99), "status_max_ms": pct(status_lat, 100),
        "status_p99_ms_first_10s": pct(early, 99), "status_p99_ms_after_10s": pct(later, 99),
        "submit_p50_ms": pct(submit_lat, 50), "submit_p99_ms": pct(submit_lat, 99),
        "turnaround_p50_s": pct(turnaround, 50, 1), "turnaround_p99_s": pct(turnaround, 99, 1),
        "queued_p50_s": pct(queued, 50, 1), "computing_p50_s": pct(computing, 50, 1),
        "large_job_chunks": big_chunks,
        "large_job_status_at_end": big_status.get("status"),
        "large_job_progress_at_end": big_status.get("progress"),
        "large_job_running_at_end": running_at_end,
        "large_job_finished_after_s": None if finished_at is None else round(finished_at - t0, 1),
        "cpus": os.cpu_count(), "loadavg_1m_before": round(load_before[0], 2),
        "loadavg_1m_after": round(os.getloadavg()[0], 2),
    }))
    if not running_at_end:
        print("warning: the large job was not running to the end; the cluster was not saturated for the whole "
              "measurement (give --large-omega more)", file=sys.stderr)


if __name__ == "__main__":
    main()
