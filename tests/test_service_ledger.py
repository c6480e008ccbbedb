"""The ledger: state machine in one place, per-chunk records and counts, WAL."""

from __future__ import annotations

import sqlite3

import pytest

from service.ledger import TRANSITIONS, InvalidTransition, Ledger


def test_transitions_and_progress(tmp_path):
    ledger = Ledger(tmp_path / "l.sqlite")
    job = ledger.create("a" * 32, "lyapunov", {"kind": "lyapunov"}, 4)
    assert job.status == "accepted" and job.progress == 0 and job.started is None
    with pytest.raises(InvalidTransition):
        ledger.transition(job.id, "successful")
    job = ledger.transition(job.id, "running")
    assert job.started
    assert ledger.record_chunk(job.id, 0, {"run": "x"}) is True
    assert ledger.record_chunk(job.id, 0, {"run": "y"}) is False  # a second computation is counted
    assert ledger.record_chunk(job.id, 1, computed=False) is True
    assert ledger.get(job.id).progress == 50
    rows = ledger.chunk_rows(job.id)
    assert [r["computations"] for r in rows] == [2, 1] and rows[0]["record"] == {"run": "x"}
    job = ledger.transition(job.id, "successful", "done")
    assert job.finished and job.progress == 100
    with pytest.raises(InvalidTransition):
        ledger.transition(job.id, "running")
    assert ledger.transition(job.id, "dismissed").status == "dismissed"
    assert TRANSITIONS["dismissed"] == frozenset()
    mode = sqlite3.connect(tmp_path / "l.sqlite").execute("PRAGMA journal_mode").fetchone()[0]
    assert mode == "wal"


def test_list_filters_and_pages(tmp_path):
    ledger = Ledger(tmp_path / "l.sqlite")
    for i in range(5):
        ledger.create(f"{i:032x}", "basin" if i % 2 else "lyapunov", {}, 1)
    ledger.transition(f"{0:032x}", "running")
    jobs, total = ledger.list(limit=2)
    assert total == 5 and [j.id for j in jobs] == [f"{4:032x}", f"{3:032x}"]
    jobs, total = ledger.list(kinds=["basin"])
    assert total == 2
    jobs, total = ledger.list(statuses=["running"])
    assert [j.id for j in jobs] == [f"{0:032x}"]
    assert ledger.count_active() == 5 and [j.id for j in ledger.active()][0] == f"{0:032x}"


def test_a_run_reconciled_from_the_store_and_then_reported_counts_once(tmp_path):
    """A chunk whose record the executor found in the store (a reconciliation after a worker
    died) and whose task then reported that same run was computed once, not twice; a report of
    another run of the chunk is a second computation."""
    ledger = Ledger(tmp_path / "l.sqlite")
    job = ledger.transition(ledger.create("b" * 32, "lyapunov", {"kind": "lyapunov"}, 2).id, "running")
    assert ledger.record_chunk(job.id, 7, {"run": "r1", "chunk": 7}, computed=False) is True
    assert ledger.record_chunk(job.id, 7, {"run": "r1", "chunk": 7}, computed=True) is False
    assert [r["computations"] for r in ledger.chunk_rows(job.id)] == [1]
    assert ledger.record_chunk(job.id, 7, {"run": "r2", "chunk": 7}, computed=True) is False
    assert [r["computations"] for r in ledger.chunk_rows(job.id)] == [2]


def test_the_count_of_chunks_done_follows_the_rows_and_an_older_ledger_gains_it(tmp_path):
    """A job's ``chunks_done`` is its row's count, kept as chunk rows are recorded (a second
    report of a chunk adds none) and forgotten; a ledger from before the column gains it with
    the count of the rows it holds."""
    from service import ledger as L

    path = tmp_path / "old.sqlite"
    old_schema = L._SCHEMA.replace(",\n    chunks_done INTEGER NOT NULL DEFAULT 0", "")
    assert "chunks_done" not in old_schema
    raw = sqlite3.connect(path)
    raw.executescript(old_schema)
    raw.execute("INSERT INTO jobs (id, kind, status, spec, n_chunks, created, updated) "
                "VALUES ('c', 'lyapunov', 'running', '{}', 5, 't', 't')")
    raw.executemany("INSERT INTO chunks (job_id, chunk, finished) VALUES ('c', ?, 't')", [(0,), (3,)])
    raw.commit()
    raw.close()
    ledger = Ledger(path)
    assert ledger.get("c").chunks_done == 2 and ledger.get("c").progress == 40
    assert ledger.record_chunk("c", 3, {"run": "z"}) is False and ledger.get("c").chunks_done == 2
    assert ledger.record_chunk("c", 4, {"run": "w"}) is True and ledger.get("c").chunks_done == 3
    assert ledger.list()[0][0].chunks_done == 3 and ledger.active()[0].chunks_done == 3
    ledger.forget_chunks("c")
    assert ledger.get("c").chunks_done == 0 and ledger.chunk_rows("c") == []
    job = ledger.transition(ledger.create("d" * 32, "lyapunov", {}, 2, cost=100).id, "running")
    assert ledger.in_flight() == {None: 100}
    ledger.record_chunk(job.id, 1, {"run": "v"})
    assert ledger.get(job.id).chunks_done == 1 and ledger.in_flight() == {None: 50}
