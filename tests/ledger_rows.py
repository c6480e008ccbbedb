"""A job's chunk rows as the service's ledger holds them (tests that check what a job computed)."""

from __future__ import annotations

from service.ledger import Ledger


def chunk_rows(data_dir, job_id: str) -> list[dict]:
    """The ledger's chunk rows of ``job_id`` under the server data folder ``data_dir``."""
    ledger = Ledger(data_dir / "ledger.sqlite")
    try:
        return ledger.chunk_rows(job_id)
    finally:
        ledger.close()
