"""Kernel warm-up of one worker process: every runner compiled (or loaded from numba's cache) in
named stages, in a background thread, with a state anyone can read meanwhile; the last stage
imports the code a task runs (worker.tasks), so that a ready worker's first task pays neither.

A fresh checkout has no compiled kernels: numba compiles each runner at its first call, tens of
seconds each on a small machine. DESIGN CHOICE: the warm-up runs beside the worker, not before
it: the worker joins its cluster at once and the service answers ``/health`` at once (saying
``"kernels": "warming"``), and a task that arrives meanwhile is simply run: its first kernel call
waits on numba's compiler lock until the stage compiling it ends, then finds it compiled (numba
checks for an overload again under the lock), so nothing fails because a cluster is warming.
The stages come in the order most jobs need them (the adaptive runner first: every map kind's
default), so the first job waits for as little as possible.

States, and every transition, are :meth:`Warmup.run`'s: ``pending`` → ``compiling`` (stage
k of n) → ``ready``, or ``failed`` (the stage's error kept; the first task that needs that
kernel raises it again, where it is reported against the job).
"""

from __future__ import annotations

import importlib
import threading
import time
from dataclasses import dataclass, field
from typing import Callable, Literal

import numpy as np
from numba.core.registry import CPUDispatcher

import rayduff_kernels as rk
from rayduff_kernels import adaptive_runner, fixed_runner, period_runner, settle, single, step_control

__all__ = ["STAGES", "Warmup", "WarmupState", "warm_all"]

WarmupState = Literal["pending", "compiling", "ready", "failed"]

_ONE = {"F": np.array([0.5]), "x0": 0.1}


def _adaptive() -> None:
    # both tangent counts the kinds use run the two-vector loop (adaptive_runner.py), with the check
    rk.simulate(_ONE, rk.ScanOptions(max_transient_periods=20, periods=4, samples=1, check="all"), tangents=2)


def _fixed() -> None:
    for tangents in (0, 1, 2):  # the fixed-window runner's three step loops are one function: one compile
        rk.simulate(_ONE, rk.ScanOptions(duration="fixed", transient_periods=1, periods=2, samples=1, check="all"),
                    tangents=tangents)


def _trajectory() -> None:
    rk.trajectory(_ONE, periods=1, points_per_period=4)


def _task_code() -> None:
    # a worker imports the module of the function a task names (worker.tasks: the store, zarr,
    # xarray, every kind) when its first task arrives: measured 0.6-0.9 s on the shared 2-core
    # machine, which a warm worker's first click-to-orbit paid on top of a 0.1 s trajectory
    # (benchmarks/explore_latency.py's first-round outlier). Imported here (not at the top:
    # worker.tasks imports this module) it is in place before the worker reads as ready.
    importlib.import_module("worker.tasks")


#: (name, call) of each stage, in the order they run.
STAGES: tuple[tuple[str, Callable[[], None]], ...] = (
    ("adaptive runner", _adaptive),
    ("fixed-window runner", _fixed),
    ("dense trajectory", _trajectory),
    ("task code", _task_code),
)

#: The modules whose cached dispatchers count a stage as compiled or loaded.
_KERNEL_MODULES = (adaptive_runner, fixed_runner, period_runner, step_control, settle, single)


def _cache_misses() -> int:
    """Compilations numba could not load from its on-disk cache so far, over the kernel modules."""
    n = 0
    for module in _KERNEL_MODULES:
        for obj in vars(module).values():
            if isinstance(obj, CPUDispatcher):
                n += sum(obj.stats.cache_misses.values())
    return n


@dataclass
class Warmup:
    """The warm-up of this process's kernels: ``state``, the stage under way (``stage``, 1-based
    ``done + 1`` of ``total``) and each finished stage's seconds and whether numba compiled it
    (``compiled``) or loaded it from its cache."""

    stages: tuple[tuple[str, Callable[[], None]], ...] = STAGES
    state: WarmupState = "pending"
    stage: str | None = None
    done: int = 0
    finished: list[dict] = field(default_factory=list)
    error: str | None = None
    started: float | None = None
    _thread: threading.Thread | None = field(default=None, repr=False)

    @property
    def total(self) -> int:
        return len(self.stages)

    def start(self) -> "Warmup":
        """Run the stages in a daemon thread (once); returns at once."""
        if self._thread is None:
            self._thread = threading.Thread(target=self.run, name="rayduff-kernel-warmup", daemon=True)
            self._thread.start()
        return self

    def wait(self, timeout: float | None = None) -> bool:
        """Block until the warm-up has ended (ready or failed); whether it has."""
        if self._thread is not None:
            self._thread.join(timeout)
        return self.state in ("ready", "failed")

    def run(self) -> None:
        """Every stage in order, in this thread; every state transition is here."""
        self.started = time.monotonic()
        for name, call in self.stages:
            self.state, self.stage = "compiling", name
            misses = _cache_misses()
            t0 = time.monotonic()
            try:
                call()
            except Exception as exc:  # noqa: BLE001  (kept and shown; the task that needs it raises it again)
                self.state, self.error = "failed", f"{name}: {type(exc).__name__}: {exc}"
                return
            self.finished.append({"stage": name, "seconds": round(time.monotonic() - t0, 2),
                                  "compiled": _cache_misses() > misses})
            self.done += 1
        self.state, self.stage = "ready", None

    def snapshot(self) -> dict:
        """A JSON-able copy of the state: state, stage, done, total, finished, error."""
        return {"state": self.state, "stage": self.stage, "done": self.done, "total": self.total,
                "finished": list(self.finished), "error": self.error}


def warm_all() -> Warmup:
    """Every stage, here and now (the image build and ``rayduff serve``'s tests use it)."""
    w = Warmup()
    w.run()
    if w.state == "failed":
        raise RuntimeError(f"kernel warm-up failed: {w.error}")
    return w
