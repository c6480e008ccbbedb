"""The worker: scan specifications, chunk planning, the scan kinds, and the tasks a dask worker runs (no HTTP)."""
