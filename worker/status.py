"""The states of a job, the one status type every layer imports (the ledger's transitions use it)."""

from __future__ import annotations

from typing import Literal, get_args

__all__ = ["JobStatus", "STATUSES", "TERMINAL", "ACTIVE"]

#: A job's status, as the OGC API - Processes statusInfo names it.
JobStatus = Literal["accepted", "running", "successful", "failed", "dismissed"]

#: Every status, in the order a job goes through them.
STATUSES: tuple[JobStatus, ...] = get_args(JobStatus)

#: Statuses a job never leaves (except for ``dismissed``, which a finished job may still take).
TERMINAL: frozenset[JobStatus] = frozenset({"successful", "failed", "dismissed"})

#: Statuses of a job that is queued or computing.
ACTIVE: frozenset[JobStatus] = frozenset({"accepted", "running"})
