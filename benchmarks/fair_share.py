"""Fair shares between users (issue 23, must show 4): while user A's big job keeps both workers
busy, user B's 100-point job finishes within 10 s of its submission.

A server with two workers and a users file of A and B (loopback only). A submits a 10^6-point
Lyapunov map (1000 F x 1000 Omega, 300 + 300 forcing periods, no check: 6e8 trajectory-periods,
about ten minutes of both cores here, far more than the run lasts); once its tasks are running,
B submits --b-jobs 100-point curves one after another, each timed from its submission to
``successful`` as B's client sees it (status held with ``?wait=``). A's job is then dismissed,
finished or not. Each of B's jobs is computed (``fresh``, checked: benchmarks/_harness.py).

Why B is not queued behind A: B has less compute in flight, so each of B's tasks gets a dask
priority above every task of A's (service/quotas.py, service/executor.py task_priority); B waits
only for a worker to finish the chunk it is on (A's chunks of --a-chunk-points points), never
for A's queue.

Prints one JSON line: B's turnarounds (s), their max against the 10 s target, A's progress at
the start and the end of B's jobs (it must still be running: else the workers were not busy),
and the load average.

    python benchmarks/fair_share.py [--b-jobs 5 --a-chunk-points 1024]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import httpx

from _harness import Server, submit, wait

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))
from service.users import add_user  # noqa: E402  (the repository's own, after the path is set)

TARGET_S = 10.0


def a_job(chunk_points: int) -> dict:
    return {"axes": {"F": {"start": 0.0, "stop": 3.0, "num": 1000}, "Omega": {"start": 0.8, "stop": 1.4, "num": 1000}},
            "options": {"duration": "fixed", "transient_periods": 300, "periods": 300, "check": "none",
                        "chunk_points": chunk_points}}


def b_job(k: int) -> dict:
    return {"params": {"x0": 0.1 + 0.01 * k}, "axes": {"F": {"start": 0.1, "stop": 1.0, "num": 100}},
            "options": {"duration": "fixed", "transient_periods": 300, "periods": 300, "check": "none"}}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--b-jobs", type=int, default=5, help="B's 100-point jobs, one after another")
    ap.add_argument("--a-chunk-points", type=int, default=1024, help="points per chunk of A's job")
    args = ap.parse_args()
    folder = Path(tempfile.mkdtemp(prefix="rayduff-fair-"))
    users = folder / "users.json"
    tokens = {name: add_user(users, name) for name in ("alice", "bob")}
    load_before = os.getloadavg()
    with Server(workers=2, extra=["--users-file", str(users)]) as server:
        a = httpx.Client(base_url=server.url, headers={"Authorization": f"Bearer {tokens['alice']}"}, timeout=60)
        b = httpx.Client(base_url=server.url, headers={"Authorization": f"Bearer {tokens['bob']}"}, timeout=60)
        t0 = time.monotonic()
        big = submit(a, "lyapunov", a_job(args.a_chunk_points))
        while True:  # A's tasks are out: the workers are busy with them
            info = a.get(f"/jobs/{big}").json()
            if info["status"] == "running" and info.get("chunksDone", 0) >= 2:
                break
            if info["status"] not in ("accepted", "running") or time.monotonic() - t0 > 300:
                raise RuntimeError(f"A's job did not get going: {info}")
            time.sleep(0.5)
        a_start = info
        turnarounds = []
        for k in range(args.b_jobs):
            t = time.monotonic()
            job = submit(b, "lyapunov", b_job(k))
            done = wait(b, job, timeout=120)
            turnarounds.append(round(time.monotonic() - t, 2))
            if done["status"] != "successful":
                raise RuntimeError(f"B's job ended {done['status']}: {done.get('message')}")
        a_end = a.get(f"/jobs/{big}").json()
        a.delete(f"/jobs/{big}")
        a.close()
        b.close()
    print(json.dumps({
        "b_jobs": args.b_jobs, "b_points": 100, "b_turnaround_s": turnarounds, "b_max_s": max(turnarounds),
        "target_s": TARGET_S, "within_target": max(turnarounds) <= TARGET_S,
        "a_points": 10**6, "a_chunk_points": args.a_chunk_points, "a_chunks": a_start["chunks"],
        "a_chunks_done_at_b_start": a_start["chunksDone"], "a_chunks_done_at_b_end": a_end["chunksDone"],
        "a_running_at_end": a_end["status"] == "running",
        "loadavg_before": [round(x, 2) for x in load_before], "loadavg_after": [round(x, 2) for x in os.getloadavg()],
    }))
    return 0 if max(turnarounds) <= TARGET_S and a_end["status"] == "running" else 1


if __name__ == "__main__":
    sys.exit(main())
