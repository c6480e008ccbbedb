"""The errors the rayduff client raises: the server's problem details, busy servers, failed jobs."""

from __future__ import annotations

import json
from typing import Any, Mapping

import httpx

__all__ = ["RayduffError", "ProblemError", "ServerBusy", "JobFailed", "JobNotFinished", "problem_of"]


class RayduffError(Exception):
    """Base class of every error this client raises."""


class ProblemError(RayduffError):
    """A non-2xx HTTP answer; carries the RFC 7807 problem detail of the server.

    ``problem`` is the decoded body (a dict; for a non-JSON body, ``{"detail": text}``);
    ``status``, ``title``, ``detail``, ``type`` are its members (``status`` falls back to the
    HTTP status code).
    """

    def __init__(self, status: int, problem: Mapping[str, Any], *, method: str = "", url: str = ""):
        self.problem = dict(problem)
        self.status = int(self.problem.get("status") or status)
        self.title = self.problem.get("title") or httpx.codes.get_reason_phrase(status) or "error"
        self.detail = self.problem.get("detail")
        self.type = self.problem.get("type")
        self.method = method
        self.url = url
        super().__init__(self._message())

    def _message(self) -> str:
        msg = f"{self.status} {self.title}"
        if self.detail:
            detail = self.detail if isinstance(self.detail, str) else json.dumps(self.detail)
            msg += f": {detail}"
        extra = {k: v for k, v in self.problem.items() if k not in ("type", "title", "status", "detail", "instance")}
        if extra:
            msg += f" {json.dumps(extra, default=str)}"
        if self.method and self.url:
            msg += f" ({self.method} {self.url})"
        return msg


class ServerBusy(ProblemError):
    """A 429 or 503 answer still given after the client's retries (:data:`rayduff.client.RETRY_STATUSES`);
    ``tries`` requests were made, ``waited`` seconds spent between them."""

    def __init__(self, status: int, problem: Mapping[str, Any], *, method: str = "", url: str = "",
                 tries: int = 1, waited: float = 0.0, retry_after: float | None = None):
        self.tries, self.waited, self.retry_after = int(tries), float(waited), retry_after
        super().__init__(status, problem, method=method, url=url)

    def _message(self) -> str:
        after = f"; the server asks to retry after {self.retry_after:g} s" if self.retry_after is not None else ""
        if self.status == 429:
            todo = ("the service is at its limit of queued jobs: wait for jobs to finish (`rayduff list --status "
                    "running`), dismiss ones you no longer need, or ask its operator to raise --max-queued-jobs")
        else:
            todo = ("the service is unavailable (starting, stopping, or without its dask cluster): try again later, "
                    "and check GET /health")
        return (f"{super()._message()}; still refused after {self.tries} tries over {self.waited:.0f} s{after}. "
                f"What to do: {todo}; or let the client wait longer: Client(retries=..., retry_wait=SECONDS)")


class JobFailed(RayduffError):
    """The job ended ``failed`` or ``dismissed``; ``info`` is its last statusInfo."""

    def __init__(self, info: Mapping[str, Any], hint: str = ""):
        self.info = dict(info)
        self.status = self.info.get("status")
        message = self.info.get("message") or ""
        super().__init__(f"job {self.info.get('jobID')} {self.status}" + (f": {message}" if message else "")
                         + (f"; {hint}" if hint else ""))


class JobNotFinished(RayduffError):
    """The job's result was asked for before the job finished; ``info`` is its statusInfo
    (``status`` accepted or running) or says what its store says."""

    def __init__(self, info: Mapping[str, Any]):
        self.info = dict(info)
        self.status = self.info.get("status")
        pct = self.info.get("progress")
        done = f" ({float(pct):.0f} % done)" if isinstance(pct, (int, float)) else ""
        super().__init__(
            f"job {self.info.get('jobID')} is {self.status}{done}: its store holds only the chunks computed so far. "
            f"Wait for it (job.wait(), `rayduff wait`), or ask for what is there: job.dataset(partial=True) "
            f"(points not computed yet read as missing, NaN)")


def problem_of(response: httpx.Response) -> dict:
    """The RFC 7807 problem of an error answer (``{"detail": text}`` for a body that is not JSON)."""
    try:
        body = response.json()
    except ValueError:
        body = None
    if isinstance(body, dict):
        return body
    text = response.text.strip()
    return {"detail": text or None}
