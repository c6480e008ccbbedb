"""Service settings: each one has a default, a ``RAYDUFF_*`` environment variable and a flag.

Precedence: command-line flag > environment variable > default. :func:`Settings.from_env`
reads the environment; :meth:`Settings.with_overrides` applies flags (``None`` = not given).
"""

from __future__ import annotations

import dataclasses
import json
import os
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, Mapping

__all__ = ["Settings", "ENV_PREFIX"]

ENV_PREFIX = "RAYDUFF_"


def _meta(env: str, help: str):
    return {"env": ENV_PREFIX + env, "help": help}


@dataclass(frozen=True)
class Settings:
    data_dir: str = field(default="./rayduff-data", metadata=_meta("DATA_DIR", "folder of the ledger (and of the stores unless --store-root)"))
    store_root: str | None = field(default=None, metadata=_meta("STORE_ROOT", "where job stores go: a path or fsspec URL (default DATA_DIR/jobs)"))
    host: str = field(default="127.0.0.1", metadata=_meta("HOST", "interface the API binds to"))
    port: int = field(default=8000, metadata=_meta("PORT", "API port"))
    scheduler: str | None = field(default=None, metadata=_meta("SCHEDULER", "address of an existing dask scheduler (tcp://HOST:8786); default: an embedded LocalCluster"))
    workers: int = field(default=2, metadata=_meta("WORKERS", "worker processes of the embedded LocalCluster"))
    threads_per_worker: int = field(default=1, metadata=_meta("THREADS_PER_WORKER", "threads per embedded worker process"))
    worker_nice: int = field(default=10, metadata=_meta(
        "WORKER_NICE", "CPU niceness (0..19) the dask worker processes are lowered to, so that on a machine they "
        "share with the API a status request gets a core at once; 0 leaves them as they are (applied by a "
        "worker plugin to every worker of the cluster, embedded or at --scheduler)"))
    max_points: int = field(default=1_000_000, metadata=_meta("MAX_POINTS", "most grid points (trajectories) per job"))
    max_result_bytes: int = field(default=4 * 2**30, metadata=_meta("MAX_RESULT_BYTES", "largest result dataset of one job, in bytes"))
    max_queued_jobs: int = field(default=100, metadata=_meta("MAX_QUEUED_JOBS", "most jobs accepted or running at once"))
    max_request_bytes: int = field(default=1_000_000, metadata=_meta("MAX_REQUEST_BYTES", "largest request body, in bytes"))
    chunk_retries: int = field(default=2, metadata=_meta("CHUNK_RETRIES", "times a failing chunk task is retried before its job fails"))
    log_level: str = field(default="info", metadata=_meta("LOG_LEVEL", "log level (debug, info, warning, error)"))
    storage_options: str | None = field(default=None, repr=False, metadata=_meta(
        "STORAGE_OPTIONS", "fsspec storage options of STORE_ROOT, as a JSON object (for s3://: "
        '{"endpoint_url": "http://127.0.0.1:9000"}, "key", "secret", ...); credentials may instead come '
        "from the standard AWS_* environment variables (AWS_ACCESS_KEY_ID, AWS_SECRET_ACCESS_KEY, "
        "AWS_ENDPOINT_URL), read by s3fs in the service and in every worker"))
    token: str | None = field(default=None, repr=False, metadata=_meta(
        "TOKEN", "bearer token: when set, every request but GET /health needs 'Authorization: Bearer TOKEN' "
        "(401 otherwise); when not set, keep --host on loopback"))

    # ------------------------------------------------------------------ derived
    @property
    def ledger_path(self) -> Path:
        return Path(self.data_dir) / "ledger.sqlite"

    @property
    def storage_options_dict(self) -> dict[str, Any]:
        """:attr:`storage_options` parsed (``{}`` when not set)."""
        return dict(json.loads(self.storage_options)) if self.storage_options else {}

    @property
    def stores(self) -> str:
        """The data root for job stores (path or URL)."""
        if self.store_root:
            return self.store_root
        return str(Path(self.data_dir).resolve() / "jobs")

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_env(cls, environ: Mapping[str, str] | None = None, **overrides: Any) -> "Settings":
        environ = os.environ if environ is None else environ
        values: dict[str, Any] = {}
        for f in fields(cls):
            raw = environ.get(f.metadata["env"])
            if raw is not None and raw != "":
                values[f.name] = _convert(f, raw)
        s = cls(**values)
        return s.with_overrides(**overrides)

    def with_overrides(self, **overrides: Any) -> "Settings":
        given = {k: v for k, v in overrides.items() if v is not None}
        unknown = set(given) - {f.name for f in fields(self)}
        if unknown:
            raise TypeError(f"unknown settings: {', '.join(sorted(unknown))}")
        s = dataclasses.replace(self, **given)
        s.validate()
        return s

    def validate(self) -> None:
        for name in ("workers", "threads_per_worker", "max_points", "max_result_bytes", "max_queued_jobs", "max_request_bytes"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name}: must be >= 1")
        if not 0 <= self.worker_nice <= 19:
            raise ValueError("worker_nice: must be in 0..19")
        if self.chunk_retries < 0:
            raise ValueError("chunk_retries: must be >= 0")
        if not 0 <= self.port <= 65535:
            raise ValueError("port: must be in 0..65535")
        if self.storage_options:
            try:
                opts = json.loads(self.storage_options)
            except ValueError as exc:
                raise ValueError(f"storage_options: not JSON: {exc}") from None
            if not isinstance(opts, dict):
                raise ValueError("storage_options: must be a JSON object")
        if self.token is not None and (len(self.token) < 8 or any(c.isspace() for c in self.token)):
            raise ValueError("token: must be at least 8 characters, without spaces")

    @classmethod
    def describe(cls) -> dict[str, dict[str, Any]]:
        """Name → {env, help, default, type}: what the CLI builds its flags from."""
        out = {}
        for f in fields(cls):
            out[f.name] = {**f.metadata, "default": f.default, "type": _base_type(f)}
        return out


def _base_type(f) -> type:
    """``int`` for an integer setting, else ``str`` (the annotations are strings here)."""
    return int if "int" in str(f.type) else str


def _convert(f, raw: str):
    typ = _base_type(f)
    try:
        return typ(raw)
    except ValueError:
        raise ValueError(f"{f.metadata['env']}: must be {'an integer' if typ is int else 'a string'}, got {raw!r}") from None
