"""A dask worker preload, for tests only: holds chosen chunk tasks back until a file appears.

A test starts a server whose environment names this file as every worker's preload and says
what to hold (:func:`server_env`); each worker process then wraps
:func:`worker.tasks.run_chunk` (the function the service submits, found by name when a task
arrives) so that a chunk task whose number is listed waits, before it computes anything,
until the ``release`` file exists, or its own release file ``{release}.{chunk}`` (so a test can
release held tasks one by one), or ``timeout`` seconds have passed. A stage task (a level of a
refined map) is a task number like any other. A held task leaves the
worker's thread pool while it waits (``distributed.secede``), so the other tasks still run.
Each hold appends ``"{job_id} {chunk}"`` to ``log``. Nothing of this is in production code.
"""

from __future__ import annotations

import functools
import importlib
import json
import os
import time
from pathlib import Path

ENV = "RAYDUFF_TEST_HOLD"


def server_env(chunks, release: Path, log: Path, timeout: float = 240.0) -> dict[str, str]:
    """Environment of a server whose workers hold chunk tasks ``chunks`` of every job."""
    return {
        "DASK_DISTRIBUTED__WORKER__PRELOAD": json.dumps([str(Path(__file__).resolve())]),
        ENV: json.dumps({"chunks": sorted(int(c) for c in chunks), "release": str(release), "log": str(log),
                         "timeout": float(timeout)}),
    }


def held_log(log: Path) -> list[tuple[str, int]]:
    """The (job_id, chunk) holds logged so far."""
    try:
        lines = Path(log).read_text().split("\n")
    except OSError:
        return []
    return [(job, int(chunk)) for job, chunk in (line.split() for line in lines if line.strip())]


def dask_setup(dask_worker) -> None:  # noqa: D401  (the preload hook distributed calls)
    raw = os.environ.get(ENV)
    if not raw:
        return
    config = json.loads(raw)
    hold, release, log = set(config["chunks"]), Path(config["release"]), Path(config["log"])
    timeout = float(config["timeout"])
    tasks = importlib.import_module("worker.tasks")
    if getattr(tasks.run_chunk, "_held", False):
        return
    original = tasks.run_chunk

    @functools.wraps(original)
    def run_chunk(task):
        chunk = int(task["chunk"])
        if chunk in hold:
            from distributed import rejoin, secede

            from worker.planning import plan
            from worker.spec import ScanSpec

            if not plan(ScanSpec.from_json(task["spec"])).is_check(chunk):
                with open(log, "a") as f:
                    f.write(f"{task['job_id']} {chunk}\n")
                secede()
                own = release.with_name(f"{release.name}.{chunk}")
                deadline = time.monotonic() + timeout
                while not release.exists() and not own.exists() and time.monotonic() < deadline:
                    time.sleep(0.05)
                rejoin()
        return original(task)

    run_chunk._held = True
    tasks.run_chunk = run_chunk
