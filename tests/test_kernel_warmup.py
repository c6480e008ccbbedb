"""The kernels warm beside the service, not before it (issue 20 item 1): ``/health`` answers while
the workers compile and says so, a job submitted meanwhile is accepted and ends successful,
``rayduff serve`` prints a line per stage; and the warm-up's states move as documented."""

from __future__ import annotations

import re
import time

import httpx
import pytest

from conftest import submit, wait_job
from service import kernel_warmup
from service.kernel_warmup import SILENT_HOLD_S, WarmupWatch, overall
from worker.warmup import STAGES, Warmup


def test_stages_run_in_order_and_end_ready():
    ran = []
    w = Warmup(stages=(("one", lambda: ran.append(1)), ("two", lambda: ran.append(2))))
    assert w.snapshot()["state"] == "pending" and w.total == 2
    w.start().wait(10)
    s = w.snapshot()
    assert ran == [1, 2]
    assert (s["state"], s["stage"], s["done"], s["total"], s["error"]) == ("ready", None, 2, 2, None)
    assert [f["stage"] for f in s["finished"]] == ["one", "two"]
    assert all(f["compiled"] is False for f in s["finished"])  # no kernel compiled by these stages


def test_a_failing_stage_is_reported_and_stops_the_warm_up():
    def boom():
        raise ArithmeticError("no such kernel")

    w = Warmup(stages=(("first", lambda: None), ("second", boom), ("third", lambda: None)))
    w.run()
    s = w.snapshot()
    assert s["state"] == "failed" and s["done"] == 1
    assert s["error"] == "second: ArithmeticError: no such kernel"


def test_the_stages_seen_while_one_runs():
    started, release = [], []

    def slow():
        started.append(time.monotonic())
        while not release:
            time.sleep(0.01)

    w = Warmup(stages=(("quick", lambda: None), ("slow", slow))).start()
    deadline = time.monotonic() + 10
    while not started and time.monotonic() < deadline:
        time.sleep(0.01)
    s = w.snapshot()
    assert (s["state"], s["stage"], s["done"]) == ("compiling", "slow", 1)
    release.append(True)
    assert w.wait(10) and w.state == "ready"


def test_workers_busy_compiling_keep_their_last_answer_for_a_while(monkeypatch):
    """A worker in numba's compiler (which holds the GIL) may miss Client.run's 3 s: /health keeps
    saying "warming" from its last answer, and says "unknown" only once that is SILENT_HOLD_S old."""
    clock = [100.0]
    monkeypatch.setattr(kernel_warmup.time, "monotonic", lambda: clock[0])
    compiling = {"state": "compiling", "stage": STAGES[0][0], "done": 0, "total": len(STAGES), "finished": [],
                 "error": None}

    class Silent:  # answers once, then times out as a busy worker does
        calls = 0

        def run(self, fn, **kwargs):
            self.calls += 1
            if self.calls == 1:
                return {"tcp://127.0.0.1:1": compiling, "tcp://127.0.0.1:2": dict(compiling)}
            raise TimeoutError("the workers did not answer within 3 s")

    client = Silent()
    watch = WarmupWatch(client)
    assert overall(watch.snapshot()) == "warming" and client.calls == 1
    clock[0] += 2.0
    assert overall(watch.snapshot()) == "warming" and client.calls == 2  # asked again, no answer
    clock[0] += SILENT_HOLD_S - 3.0  # just under the hold since the answer
    assert overall(watch.snapshot()) == "warming" and client.calls == 3
    clock[0] += 2.0  # past it
    assert watch.snapshot() == {} and overall({}) == "unknown" and client.calls == 4


def test_real_stages_load_from_the_cache_the_session_filled():
    # conftest compiled (or loaded) every runner at session start: each stage is a cache load here
    w = Warmup()
    w.run()
    assert w.state == "ready" and w.done == len(STAGES)
    assert [f["compiled"] for f in w.finished] == [False] * len(STAGES)


@pytest.mark.timeout(900)
def test_a_fresh_server_answers_while_its_kernels_compile(server_factory, tmp_path):
    """Empty numba cache: /health at once, kernels warming; a job is accepted and ends successful."""
    cache = tmp_path / "numba-cache"
    cache.mkdir()
    t0 = time.monotonic()
    server = server_factory(env={"NUMBA_CACHE_DIR": str(cache)})
    health_s = time.monotonic() - t0
    first = httpx.get(server.url + "/health", timeout=10).json()
    assert first["status"] == "ok" and first["workers"] == 2, first
    assert first["kernels"] == "warming", first  # answered before the compile ended
    assert {s["state"] for s in first["warmup"].values()} <= {"pending", "compiling"}
    assert any(s["stage"] == STAGES[0][0] for s in first["warmup"].values()), first

    job = submit(server.url, "bifurcation", {"params": {"Omega": 1.2, "gamma": -1.0, "mu": 0.25, "x0": 1.0},
                                             "axes": {"F": {"start": 0.1, "stop": 0.3, "num": 8}},
                                             "options": {"fresh": True}})
    info = wait_job(server.url, job, timeout=800)
    assert info["status"] == "successful", info

    deadline = time.monotonic() + 600
    while True:
        h = httpx.get(server.url + "/health", timeout=10).json()
        if h["kernels"] != "warming" or time.monotonic() > deadline:
            break
        time.sleep(1)
    assert h["kernels"] == "ready", h
    for s in h["warmup"].values():
        assert [f["stage"] for f in s["finished"]] == [name for name, _ in STAGES]
    # the cache was empty: the first stage was compiled, not loaded, on some worker
    assert any(s["finished"][0]["compiled"] for s in h["warmup"].values()), h

    log = server.log_text()
    assert re.search(rf"kernels tcp://\S+: stage 1 of {len(STAGES)}: adaptive runner", log), log[-3000:]
    assert re.search(r"kernels tcp://\S+: adaptive runner compiled in [\d.]+ s", log), log[-3000:]
    assert "kernels ready on 2 workers" in log, log[-3000:]
    print(f"/health after {health_s:.1f} s with an empty numba cache")
