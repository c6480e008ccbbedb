"""The job ledger: SQLite in WAL mode, one row per job and one per finished chunk.

Job states and every allowed transition are defined here and only here
(:data:`TRANSITIONS`); :meth:`Ledger.transition` refuses anything else. Progress is the
share of chunks recorded done (their count kept in the job's row: ``chunks_done``). Each recorded chunk keeps how many times it was reported
computed (``computations``), so a test can prove no chunk was computed twice.

Every job keeps its result-cache key (:mod:`service.result_cache`, indexed, so finding a
successful job of the same key is one query), the job it was served from when it was served
from a stored result (``served_from``; such a job is created ``successful`` and has no chunk
rows: nothing of it was computed), and how its results are presented (``presentation``:
the execute request's ``response`` and ``outputs``).

Every job belongs to the user who submitted it (``owner``, :mod:`service.users`) and is private
to them and the admins until shared (``shared``; who reads what is :mod:`service.access`'s).
A ledger written before owners gains both columns: its jobs have no owner (NULL) and count
as every admin's own (single-token and unauthenticated services run as an admin, so their
jobs stay where they were).

One :class:`Ledger` may be used from several threads, each on a connection of its own. A
write is one ``BEGIN IMMEDIATE`` transaction, serialised with the other writers of this
process; a read of one statement runs without an explicit transaction (SQLite gives every
statement a consistent snapshot), and never waits for a writer (WAL).
"""

from __future__ import annotations

import datetime as _dt
import json
import sqlite3
import threading
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterable

from worker.status import ACTIVE, STATUSES, TERMINAL, JobStatus

__all__ = ["Status", "STATUSES", "TRANSITIONS", "TERMINAL", "ACTIVE", "Job", "Ledger", "InvalidTransition", "now"]

#: The one status type (:mod:`worker.status`), by the name the ledger has always used.
Status = JobStatus

#: status → the statuses it may move to. Nothing else changes a job's status.
TRANSITIONS: dict[JobStatus, frozenset[JobStatus]] = {
    "accepted": frozenset({"running", "failed", "dismissed"}),
    "running": frozenset({"successful", "failed", "dismissed"}),
    "successful": frozenset({"dismissed"}),
    "failed": frozenset({"dismissed"}),
    "dismissed": frozenset(),
}
assert set(TRANSITIONS) == set(STATUSES)

#: The status of a new job.
_FIRST: JobStatus = "accepted"


def _in(statuses) -> str:
    """``('a', 'b')``: an SQL list of status literals (from the status type, never from input)."""
    return "(" + ", ".join(f"'{s}'" for s in sorted(statuses)) + ")"


class InvalidTransition(ValueError):
    pass


def now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="milliseconds").replace("+00:00", "Z")


_SCHEMA = """
CREATE TABLE IF NOT EXISTS jobs (
    seq        INTEGER PRIMARY KEY AUTOINCREMENT,
    id         TEXT NOT NULL UNIQUE,
    kind       TEXT NOT NULL,
    status     TEXT NOT NULL,
    spec       TEXT NOT NULL,
    n_chunks   INTEGER NOT NULL,
    planned    INTEGER NOT NULL DEFAULT 0,
    message    TEXT,
    created    TEXT NOT NULL,
    started    TEXT,
    finished   TEXT,
    updated    TEXT NOT NULL,
    cache_key  TEXT,
    served_from TEXT,
    presentation TEXT,
    level      INTEGER,
    levels     INTEGER,
    owner      TEXT,
    shared     INTEGER NOT NULL DEFAULT 0,
    cost       INTEGER,
    chunks_done INTEGER NOT NULL DEFAULT 0
);
CREATE INDEX IF NOT EXISTS jobs_status ON jobs(status);
CREATE TABLE IF NOT EXISTS chunks (
    job_id       TEXT NOT NULL REFERENCES jobs(id) ON DELETE CASCADE,
    chunk        INTEGER NOT NULL,
    finished     TEXT NOT NULL,
    computations INTEGER NOT NULL DEFAULT 1,
    record       TEXT,
    PRIMARY KEY (job_id, chunk)
);
"""

#: Columns added to ``jobs`` after its first version: a ledger written before them gains them
#: (NULL for the jobs already there: such a job is never served from and presents its results
#: as the default).
_ADDED_COLUMNS = {"cache_key": "TEXT", "served_from": "TEXT", "presentation": "TEXT", "level": "INTEGER",
                  "levels": "INTEGER", "owner": "TEXT", "shared": "INTEGER NOT NULL DEFAULT 0",
                  "cost": "INTEGER", "chunks_done": "INTEGER NOT NULL DEFAULT 0"}
_INDEXES = ("CREATE INDEX IF NOT EXISTS jobs_cache_key ON jobs(cache_key, status);"
            "CREATE INDEX IF NOT EXISTS jobs_owner ON jobs(owner, status);")


@dataclass(frozen=True)
class Job:
    id: str
    kind: str
    status: JobStatus
    spec: dict[str, Any]
    n_chunks: int
    chunks_done: int
    planned: bool
    message: str | None
    created: str
    started: str | None
    finished: str | None
    updated: str
    cache_key: str | None = None
    served_from: str | None = None
    #: How the results are presented: ``{"response": "document"|"raw", "outputs": [ids] | None}``.
    presentation: dict[str, Any] | None = None
    #: A job whose result is progressive (a refined map): how many of its ``levels`` are done
    #: (recorded by the executor as each completes); None for other jobs.
    level: int | None = None
    levels: int | None = None
    #: The user who submitted it (None: a job from before owners, every admin's own).
    owner: str | None = None
    #: Whether its owner shared it: then every signed-in user reads it.
    shared: bool = False

    @property
    def progress(self) -> int:
        if self.status == "successful":
            return 100
        if self.n_chunks <= 0:
            return 0
        return min(100, int(100 * self.chunks_done / self.n_chunks))


class Ledger:
    def __init__(self, path: str | Path):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._local = threading.local()
        self._lock = threading.RLock()  # serialises writers inside this process
        self._listeners: list[Callable[[str], None]] = []
        raw = self._raw()
        raw.execute("PRAGMA journal_mode=WAL")
        raw.executescript(_SCHEMA)
        with self._lock, self._conn() as c:
            have = {r["name"] for r in c.execute("PRAGMA table_info(jobs)")}
            for name, decl in _ADDED_COLUMNS.items():
                if name not in have:
                    c.execute(f"ALTER TABLE jobs ADD COLUMN {name} {decl}")
            if "chunks_done" not in have:  # the count of the rows a ledger before it holds
                c.execute("UPDATE jobs SET chunks_done = (SELECT COUNT(*) FROM chunks k WHERE k.job_id = jobs.id)")
        raw.executescript(_INDEXES)

    def _raw(self) -> sqlite3.Connection:
        conn = getattr(self._local, "conn", None)
        if conn is None:
            conn = sqlite3.connect(self.path, timeout=30, isolation_level=None, check_same_thread=True)
            conn.row_factory = sqlite3.Row
            conn.execute("PRAGMA foreign_keys=ON")
            conn.execute("PRAGMA synchronous=NORMAL")
            conn.execute("PRAGMA busy_timeout=30000")
            self._local.conn = conn
        return conn

    def _conn(self, *, write: bool = True) -> "_Tx":
        """A write transaction (``with self._lock, self._conn() as c``), or a read of several statements."""
        return _Tx(self._raw(), immediate=write)

    def _read(self, sql: str, args: Iterable[Any] = ()) -> list[sqlite3.Row]:
        """One read-only statement, in its own implicit transaction.

        DESIGN CHOICE: GET /jobs/{id} is the hottest path of the service (every client polls it).
        An explicit BEGIN … COMMIT around a single SELECT added two more calls into SQLite, each
        releasing and re-taking the GIL, for no gain in consistency: one statement, its
        correlated subquery included, already reads one snapshot. Alone that is only 17 -> 16 us
        a read; under load every GIL hand-off may wait for another thread of the API process.
        In WAL mode a read does not wait for writers.
        """
        return self._raw().execute(sql, tuple(args)).fetchall()

    def close(self) -> None:
        conn = getattr(self._local, "conn", None)
        if conn is not None:
            conn.close()
            self._local.conn = None

    # ------------------------------------------------------------------ jobs
    def create(self, job_id: str, kind: str, spec: dict[str, Any], n_chunks: int, *, cache_key: str | None = None,
               presentation: dict[str, Any] | None = None, levels: int | None = None,
               owner: str | None = None, cost: int | None = None) -> Job:
        """Record a new job of ``n_chunks`` tasks; ``levels``: the progressive levels of its
        result (a refined map; its ``level`` starts at 0), None for a job of none; ``owner``: who
        submitted it; ``cost``: its compute estimate (trajectory-periods, :mod:`service.quotas`)."""
        t = now()
        with self._lock, self._conn() as c:
            c.execute(
                "INSERT INTO jobs (id, kind, status, spec, n_chunks, created, updated, cache_key, presentation, level, "
                "levels, owner, cost) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                (job_id, kind, _FIRST, json.dumps(spec, sort_keys=True), int(n_chunks), t, t, cache_key, _dumps(presentation),
                 0 if levels else None, int(levels) if levels else None, owner, cost),
            )
        return self.get(job_id)  # type: ignore[return-value]

    def create_served(self, job_id: str, kind: str, spec: dict[str, Any], n_chunks: int, *, cache_key: str,
                      served_from: str, presentation: dict[str, Any] | None = None,
                      levels: int | None = None, owner: str | None = None) -> Job | None:
        """Record a job served from the stored result of ``served_from``: created ``successful``
        (started and finished at its creation), no chunk rows. None, and nothing recorded, if
        ``served_from`` is no longer successful (dismissed meanwhile): checked in the same
        transaction as the insert.

        DESIGN CHOICE: the one place a job is created in a terminal state, outside
        :data:`TRANSITIONS`: nothing of it runs, so it never passes through accepted and running
        (a client that reads its creation response sees it done)."""
        t = now()
        with self._lock, self._conn() as c:
            row = c.execute("SELECT status FROM jobs WHERE id = ?", (served_from,)).fetchone()
            if row is None or row["status"] != "successful":
                return None
            c.execute(
                "INSERT INTO jobs (id, kind, status, spec, n_chunks, planned, message, created, started, finished, "
                "updated, cache_key, served_from, presentation, level, levels, owner) "
                "VALUES (?, ?, 'successful', ?, ?, 1, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                (job_id, kind, json.dumps(spec, sort_keys=True), int(n_chunks),
                 f"served from the stored result of job {served_from}", t, t, t, t, cache_key, served_from,
                 _dumps(presentation), int(levels) if levels else None, int(levels) if levels else None, owner),
            )
        for listener in list(self._listeners):
            listener(job_id)
        return self.get(job_id)

    def find_cached(self, cache_key: str, *, reader: str | None = None) -> Job | None:
        """The newest successful job of ``cache_key`` (one indexed query), or None; ``reader``: only
        a job that user owns or that is shared (None: any job)."""
        where, args = ["j.cache_key = ?", "j.status = 'successful'"], [cache_key]
        if reader is not None:
            where.append("(j.owner = ? OR j.shared = 1)")
            args.append(reader)
        rows = self._read(_SELECT + " WHERE " + " AND ".join(where) + " ORDER BY j.seq DESC LIMIT 1", args)
        return _job(rows[0]) if rows else None

    def set_shared(self, job_id: str, shared: bool) -> Job | None:
        """Share the job with every signed-in user (or no longer); None if there is no such job."""
        with self._lock, self._conn() as c:
            c.execute("UPDATE jobs SET shared = ?, updated = ? WHERE id = ?", (int(bool(shared)), now(), job_id))
        return self.get(job_id)

    def get(self, job_id: str) -> Job | None:
        rows = self._read(_SELECT + " WHERE j.id = ?", (job_id,))
        return _job(rows[0]) if rows else None

    def list(
        self, *, statuses: Iterable[str] | None = None, kinds: Iterable[str] | None = None, limit: int = 100,
        offset: int = 0, created_from: str | None = None, created_to: str | None = None,
        min_duration: float | None = None, max_duration: float | None = None, at: str | None = None,
        owner: str | None = None, or_unowned: bool = False, reader: str | None = None,
    ) -> tuple[list[Job], int]:
        """Jobs newest first, filtered; returns (page, number matched).

        ``created_from``/``created_to``: ``created`` within these bounds (both included; ledger
        time strings, :func:`now`'s format, which sort as the instants they name).
        ``min_duration``/``max_duration`` (seconds, both included): a job's duration is
        ``finished - started`` once it ended, ``at - started`` while it runs (``at``: the time
        of the request, default now); a job without a start, or ended without one, has none and
        is left out when either is given, as are accepted jobs (OGC /req/job-list/duration-response).

        ``owner``: only that user's jobs (``or_unowned``: and those of no owner); ``reader``: only
        jobs that user owns or that are shared (None: every job).
        """
        where, args = [], []
        if owner is not None:
            where.append("(j.owner = ? OR j.owner IS NULL)" if or_unowned else "j.owner = ?")
            args.append(owner)
        if reader is not None:
            where.append("(j.owner = ? OR j.shared = 1)")
            args.append(reader)
        statuses, kinds = list(statuses or []), list(kinds or [])
        if statuses:
            where.append(f"j.status IN ({','.join('?' * len(statuses))})")
            args += statuses
        if kinds:
            where.append(f"j.kind IN ({','.join('?' * len(kinds))})")
            args += kinds
        if created_from is not None:
            where.append("j.created >= ?")
            args.append(created_from)
        if created_to is not None:
            where.append("j.created <= ?")
            args.append(created_to)
        if min_duration is not None or max_duration is not None:
            # julianday() reads the ledger's time strings (ISO 8601 with 'Z'); its difference in
            # days, as a double near 2.45e6, is off by ~1e-5 s, so it is rounded to the
            # milliseconds the ledger records (else a job of 5.000 s did not match maxDuration=5)
            duration = ("ROUND((CASE WHEN j.status = 'running' THEN julianday(?) - julianday(j.started) "
                        f"WHEN j.status IN {_in(TERMINAL)} THEN julianday(j.finished) - "
                        "julianday(j.started) END) * 86400000.0)")
            where.append("j.started IS NOT NULL")
            for bound, op in ((min_duration, ">="), (max_duration, "<=")):
                if bound is not None:
                    where.append(f"{duration} {op} ?")
                    args += [at or now(), round(float(bound) * 1000.0)]
        cond = (" WHERE " + " AND ".join(where)) if where else ""
        with self._conn(write=False) as c:  # two statements, one snapshot
            total = c.execute(f"SELECT COUNT(*) FROM jobs j{cond}", args).fetchone()[0]
            rows = c.execute(_SELECT + cond + " ORDER BY j.seq DESC LIMIT ? OFFSET ?", args + [int(limit), int(offset)]).fetchall()
        return [_job(r) for r in rows], int(total)

    def in_flight(self) -> dict[str | None, int]:
        """Owner → the compute estimate (trajectory-periods) of their jobs accepted or running, the
        part of each not yet recorded done (a job of no recorded cost counts 0)."""
        rows = self._read(
            "SELECT j.owner, SUM(COALESCE(j.cost, 0) * (j.n_chunks - MIN(j.n_chunks, j.chunks_done)) / MAX(j.n_chunks, 1)) "
            f"FROM jobs j WHERE j.status IN {_in(ACTIVE)} GROUP BY j.owner")
        return {r[0]: int(r[1] or 0) for r in rows}

    def count_active(self) -> int:
        return int(self._read(f"SELECT COUNT(*) FROM jobs WHERE status IN {_in(ACTIVE)}")[0][0])

    def active(self) -> list[Job]:
        """Jobs accepted or running, oldest first (the order they resume in)."""
        return [_job(r) for r in self._read(_SELECT + f" WHERE j.status IN {_in(ACTIVE)} ORDER BY j.seq")]

    def transition(self, job_id: str, new: JobStatus, message: str | None = None) -> Job:
        """Move a job to ``new``; :class:`InvalidTransition` if the state machine forbids it."""
        if new not in STATUSES:
            raise InvalidTransition(f"status: unknown status {new!r}")
        t = now()
        with self._lock, self._conn() as c:
            row = c.execute("SELECT status FROM jobs WHERE id = ?", (job_id,)).fetchone()
            if row is None:
                raise KeyError(job_id)
            old = row["status"]
            if new not in TRANSITIONS[old]:
                raise InvalidTransition(f"status: job {job_id} cannot go from {old} to {new}")
            sets = ["status = ?", "updated = ?"]
            args: list[Any] = [new, t]
            if new == "running":
                sets.append("started = COALESCE(started, ?)")
                args.append(t)
            if new in TERMINAL:
                sets.append("finished = ?")
                args.append(t)
            if message is not None:
                sets.append("message = ?")
                args.append(message)
            c.execute(f"UPDATE jobs SET {', '.join(sets)} WHERE id = ?", args + [job_id])
        for listener in list(self._listeners):
            listener(job_id)
        return self.get(job_id)  # type: ignore[return-value]

    def add_listener(self, listener: Callable[[str], None]) -> None:
        """Call ``listener(job_id)`` after every committed status transition (in the thread that
        made it; it must not block)."""
        self._listeners.append(listener)

    def set_message(self, job_id: str, message: str) -> None:
        with self._lock, self._conn() as c:
            c.execute("UPDATE jobs SET message = ?, updated = ? WHERE id = ?", (message, now(), job_id))

    def set_level(self, job_id: str, level: int) -> None:
        """Record that ``level`` of the job's progressive levels are done (a job that has levels)."""
        with self._lock, self._conn() as c:
            c.execute("UPDATE jobs SET level = ?, updated = ? WHERE id = ? AND levels IS NOT NULL",
                      (int(level), now(), job_id))

    def set_planned(self, job_id: str) -> None:
        with self._lock, self._conn() as c:
            c.execute("UPDATE jobs SET planned = 1, updated = ? WHERE id = ?", (now(), job_id))

    # ------------------------------------------------------------------ chunks
    def record_chunk(self, job_id: str, chunk: int, record: dict[str, Any] | None = None, *, computed: bool = True) -> bool:
        """Record chunk ``chunk`` of ``job_id`` done; returns True if it was not recorded before.

        ``computed``: this report is one computation of the chunk (counted in
        ``computations``); False when only reconciling a record found in the store. A
        computation is counted once, by its ``run``: the report of a run already recorded
        (reconciled from the store while its task was still reporting) adds nothing.
        Nothing is recorded for a job no longer accepted or running (checked in the same
        transaction as the insert, so no chunk is recorded after a dismissal).
        """
        t = now()
        with self._lock, self._conn() as c:
            row = c.execute("SELECT status FROM jobs WHERE id = ?", (job_id,)).fetchone()
            if row is None or row["status"] not in ACTIVE:
                return False  # dismissed (or failed) meanwhile: nothing is recorded after that
            cur = c.execute(
                "INSERT INTO chunks (job_id, chunk, finished, computations, record) VALUES (?, ?, ?, ?, ?) "
                "ON CONFLICT (job_id, chunk) DO NOTHING",
                (job_id, int(chunk), t, 1, json.dumps(record or {}, sort_keys=True)),
            )
            new = cur.rowcount == 1
            if not new and computed and not self._same_run(c, job_id, chunk, record):
                c.execute(
                    "UPDATE chunks SET computations = computations + 1 WHERE job_id = ? AND chunk = ?",
                    (job_id, int(chunk)),
                )
            c.execute("UPDATE jobs SET updated = ?, chunks_done = chunks_done + ? WHERE id = ?", (t, int(new), job_id))
        return new

    @staticmethod
    def _same_run(c, job_id: str, chunk: int, record: dict[str, Any] | None) -> bool:
        """Whether ``record`` is the run the chunk's row already holds.

        DESIGN CHOICE: a worker killed mid-job makes the executor reconcile the job from the
        store (:meth:`service.executor.Executor._start_job`); a task finishing at that moment has
        its record found there (recorded, ``computed=False``) and then reports it itself. Counted
        by report, that one computation counted twice (tests/test_faults_worker.py, once in ~20
        runs: the chunk finished 4 ms before the reconciliation)."""
        run = (record or {}).get("run")
        if run is None:
            return False
        row = c.execute("SELECT record FROM chunks WHERE job_id = ? AND chunk = ?", (job_id, int(chunk))).fetchone()
        return row is not None and json.loads(row["record"] or "{}").get("run") == run

    def chunks_done(self, job_id: str) -> set[int]:
        return {int(r[0]) for r in self._read("SELECT chunk FROM chunks WHERE job_id = ?", (job_id,))}

    def chunk_rows(self, job_id: str) -> list[dict[str, Any]]:
        rows = self._read(
            "SELECT chunk, finished, computations, record FROM chunks WHERE job_id = ? ORDER BY chunk", (job_id,))
        return [{"chunk": r["chunk"], "finished": r["finished"], "computations": r["computations"],
                 "record": json.loads(r["record"] or "{}")} for r in rows]

    def forget_chunks(self, job_id: str) -> None:
        with self._lock, self._conn() as c:
            c.execute("DELETE FROM chunks WHERE job_id = ?", (job_id,))
            c.execute("UPDATE jobs SET chunks_done = 0 WHERE id = ?", (job_id,))

    def ping(self) -> bool:
        return self._read("SELECT 1")[0][0] == 1


#: DESIGN CHOICE: a job's count of chunks done is its row's ``chunks_done``, kept in the
#: transaction that inserts (or forgets) its chunk rows, not counted at each read: every status
#: request, job list and round of the executor read it, and counted it took 14-30 ms at 10^5 rows
#: and 67 ms at 10^6 (a 10^8-point map in 1024-point chunks has 10^5; benchmarks/orchestration.py,
#: ``ledger_count_ms``; read from the row, 0.04 ms).
_SELECT = "SELECT j.* FROM jobs j"


def _dumps(value: Any) -> str | None:
    return None if value is None else json.dumps(value, sort_keys=True)


def _job(row: sqlite3.Row) -> Job:
    return Job(
        id=row["id"], kind=row["kind"], status=row["status"], spec=json.loads(row["spec"]),
        n_chunks=row["n_chunks"], chunks_done=row["chunks_done"], planned=bool(row["planned"]),
        message=row["message"], created=row["created"], started=row["started"], finished=row["finished"],
        updated=row["updated"], cache_key=row["cache_key"], served_from=row["served_from"],
        presentation=json.loads(row["presentation"]) if row["presentation"] else None,
        level=row["level"], levels=row["levels"], owner=row["owner"], shared=bool(row["shared"]),
    )


class _Tx:
    """``with ledger._conn() as c``: one transaction (IMMEDIATE to write), committed or rolled back.

    A write takes SQLite's write lock at BEGIN (waiting up to the busy timeout for another
    process's writer), so it never fails half-way upgrading a read snapshot that went stale.
    """

    def __init__(self, conn: sqlite3.Connection, *, immediate: bool = True):
        self.conn = conn
        self.begin = "BEGIN IMMEDIATE" if immediate else "BEGIN"

    def __enter__(self) -> sqlite3.Connection:
        self.conn.execute(self.begin)
        return self.conn

    def __exit__(self, exc_type, exc, tb):
        self.conn.execute("COMMIT" if exc_type is None else "ROLLBACK")
        return False
