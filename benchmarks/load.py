"""API responsiveness under load: 200 small jobs from 20 concurrent clients while a large job
saturates the cluster. Loopback only, bounded in count (200 submissions) and time (--deadline).

Reports completions, errors, and the latency of status requests (GET /jobs/{id}) p50 / p99
(target p99 < 100 ms).

    python benchmarks/load.py [--jobs 200 --clients 20 --deadline 600]
"""

from __future__ import annotations

import argparse
import json
import threading
import time

import httpx
import numpy as np

from _harness import TERMINAL, Server, submit

SMALL = {"params": {"x0": 0.5, "v0": 0.0}, "axes": {"F": {"start": 0.1, "stop": 0.5, "num": 4}},
         "options": {"transient_periods": 5, "periods": 10}}
LARGE = {"params": {"x0": 0.5, "v0": 0.0}, "axes": {"F": {"start": 0, "stop": 3, "num": 64}, "Omega": {"start": 0.8, "stop": 1.4, "num": 32}},
         "options": {"transient_periods": 300, "periods": 300}}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--jobs", type=int, default=200)
    ap.add_argument("--clients", type=int, default=20)
    ap.add_argument("--deadline", type=float, default=600.0)
    args = ap.parse_args()
    latencies: list[float] = []
    errors: list[str] = []
    done = [0]
    lock = threading.Lock()
    counter = iter(range(args.jobs))
    stop_at = time.monotonic() + args.deadline

    with Server(2, ["--max-queued-jobs", str(args.jobs + 10)]) as srv:
        with httpx.Client(base_url=srv.url, timeout=30) as c:
            big = submit(c, "lyapunov", LARGE)

        def client_loop():
            with httpx.Client(base_url=srv.url, timeout=30) as c:
                while time.monotonic() < stop_at:
                    with lock:
                        n = next(counter, None)
                    if n is None:
                        return
                    try:
                        job = submit(c, "lyapunov", SMALL)
                        while time.monotonic() < stop_at:
                            t0 = time.perf_counter()
                            r = c.get(f"/jobs/{job}")
                            dt = time.perf_counter() - t0
                            with lock:
                                latencies.append(dt)
                            r.raise_for_status()
                            status = r.json()["status"]
                            if status in TERMINAL:
                                with lock:
                                    if status == "successful":
                                        done[0] += 1
                                    else:
                                        errors.append(f"{job}: {status}")
                                break
                            time.sleep(0.05)
                    except Exception as exc:  # noqa: BLE001 - counted and reported
                        with lock:
                            errors.append(repr(exc))

        t0 = time.monotonic()
        threads = [threading.Thread(target=client_loop) for _ in range(args.clients)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        wall = time.monotonic() - t0
        with httpx.Client(base_url=srv.url, timeout=30) as c:
            big_status = c.get(f"/jobs/{big}").json()
            c.delete(f"/jobs/{big}")
    lat = np.array(latencies) * 1e3
    print(json.dumps({
        "jobs": args.jobs, "clients": args.clients, "completed": done[0], "errors": len(errors),
        "first_errors": errors[:3], "wall_s": round(wall, 1), "status_requests": int(lat.size),
        "status_p50_ms": round(float(np.percentile(lat, 50)), 2) if lat.size else None,
        "status_p99_ms": round(float(np.percentile(lat, 99)), 2) if lat.size else None,
        "large_job_progress_at_end": big_status.get("progress"),
    }))


if __name__ == "__main__":
    main()
