"""Wake-ups for requests that wait on a job (``GET /jobs/{jobID}?wait=…``).

The ledger calls :meth:`JobEvents.notify` after every status transition, from whichever
thread made it (the executor's control thread, a request's worker thread); a waiting request
sleeps in the event loop on an :class:`asyncio.Event` until then, and re-reads the ledger.

DESIGN CHOICE: a long poll instead of a client polling in a loop. A client that wants to know
the moment its job ends polled every 50-250 ms: each poll is a full request through the API
process, which shares the cores with the workers (benchmarks/scaling.py: the API process used
0.70 s of CPU during a 6.9 s job polled every 50 ms, 0.43 s polled every second), and a job's
end was seen up to one interval late. A waiting request costs nothing until the job changes,
and answers within a loop iteration of the change.
"""

from __future__ import annotations

import asyncio
import threading

__all__ = ["JobEvents"]


class JobEvents:
    """Job id → the events of the requests waiting on it, in one event loop.

    ``close()`` (at shutdown) wakes every waiter, and later waits return at once, so waiting
    requests answer with the job's current status instead of holding the server open."""

    def __init__(self) -> None:
        # reentrant: close() also runs from a signal handler, which may interrupt this thread
        # inside wait() while it holds the lock
        self._lock = threading.RLock()
        self._waiting: dict[str, set[tuple[asyncio.AbstractEventLoop, asyncio.Event]]] = {}
        self._closed = False

    def notify(self, job_id: str) -> None:
        """The job's status changed (any thread)."""
        with self._lock:
            waiters = list(self._waiting.get(job_id, ()))
        _wake(waiters)

    @property
    def closed(self) -> bool:
        return self._closed

    def close(self) -> None:
        """Wake every waiter now and from now on (the server is stopping)."""
        with self._lock:
            self._closed = True
            waiters = [w for ws in self._waiting.values() for w in ws]
        _wake(waiters)

    async def wait(self, job_id: str, timeout: float) -> bool:
        """Sleep until ``job_id`` changes or ``timeout`` seconds pass; True if it changed (or
        the server is stopping)."""
        event = asyncio.Event()
        entry = (asyncio.get_running_loop(), event)
        with self._lock:
            if self._closed:
                return True
            self._waiting.setdefault(job_id, set()).add(entry)
        try:
            await asyncio.wait_for(event.wait(), timeout)
            return True
        except asyncio.TimeoutError:
            return False
        finally:
            with self._lock:
                ws = self._waiting.get(job_id)
                if ws is not None:
                    ws.discard(entry)
                    if not ws:
                        del self._waiting[job_id]


def _wake(waiters) -> None:
    """Set each waiter's event in its own loop (callable from any thread)."""
    for loop, event in waiters:
        try:
            loop.call_soon_threadsafe(event.set)
        except RuntimeError:  # that loop is closed: nobody is waiting there any more
            pass
