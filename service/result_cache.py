"""The result cache: a request equal to a successful job's is served from that job's stored result.

A job's **cache key** is a SHA-256 over its canonical request (:func:`canonical`) and the hash of
the installed computing code (:func:`code_hash`). A request whose key equals a successful job's
(:meth:`service.ledger.Ledger.find_cached`, one indexed query) becomes a *new* job, created
``successful``, whose store is the old one's data (:meth:`worker.store.JobStore.link_result_from`:
hard links on a local data root, a copy on an fsspec one) with its own root metadata (its own
``job_id``, ``served_from`` naming the old job). The two jobs share no state the service keeps:
dismissing either removes only its own links or copy.

The option ``fresh`` (every kind has it, :data:`worker.kind_support.base.FRESH_OPTION`) asks for a new
computation; it is not part of the key, so a fresh result serves the requests after it.

DESIGN CHOICE: **a cache hit never crosses users' privacy.** A request is served only from a
job its submitter may read (:func:`service.access.cache_reader`): their own, a shared one, or
any job for an admin or under ``job_visibility = lab``. One user's private result is never
handed to another, nor is its existence told by the speed of an answer: another user's
identical request computes afresh. The served job belongs to its submitter (private until
they share it), and keeps its copy when the source is later unshared or dismissed. Keyed by
owner instead, a result shared with the lab would have been computed again for everyone.

DESIGN CHOICE: the key holds the code hash, so any edit of ``rayduff_kernels`` or ``worker``
(numerics, defaults, dataset layout) misses the cache: a stored result is only ever served by the
code that would compute it again. Hashing the files (30 of them, 190 kB here) once per process
took 1.4 ms. The versions of the libraries the numerics run on (:data:`NUMERIC_LIBRARIES`:
numba compiles the kernels, numpy and scipy compute beside them) and of Python are in the key
too: another version may round differently, and a served result is meant to be exactly what a
new computation would give.
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import json
import logging
from functools import lru_cache
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from worker.kind_support.base import PRESENTATION_OPTIONS
from worker.planning import plan

if TYPE_CHECKING:  # pragma: no cover
    from service.ledger import Job, Ledger
    from worker.spec import ScanSpec
    from worker.store import JobStore

__all__ = ["CODE_PACKAGES", "NUMERIC_LIBRARIES", "runtime_versions", "code_files", "code_hash", "canonical", "cache_key", "wants_fresh", "serve_from_cache"]

log = logging.getLogger("rayduff.service")

#: The packages whose source files make up the computing code (the numerics and the tasks).
CODE_PACKAGES = ("rayduff_kernels", "worker")


#: Distributions whose versions are part of the key (see the module's DESIGN CHOICE).
NUMERIC_LIBRARIES = ("numpy", "numba", "llvmlite", "scipy")


@lru_cache(maxsize=1)
def runtime_versions() -> dict[str, str]:
    import platform
    from importlib import metadata

    out = {"python": platform.python_version()}
    for name in NUMERIC_LIBRARIES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "absent"
    return out


def _package_dirs() -> list[Path]:
    """The folders of :data:`CODE_PACKAGES` as installed (imported) in this process."""
    import importlib

    return [Path(importlib.import_module(name).__file__).resolve().parent for name in CODE_PACKAGES]


def code_files() -> list[tuple[str, Path]]:
    """Every source file of the computing code: (name relative to its package's parent, path),
    sorted; compiled caches (``__pycache__``, numba's index files) are not sources."""
    out = []
    for root in _package_dirs():
        for path in root.rglob("*"):
            if path.is_file() and "__pycache__" not in path.parts and path.suffix not in (".pyc", ".nbi", ".nbc"):
                out.append((f"{root.name}/{path.relative_to(root).as_posix()}", path))
    return sorted(out)


@lru_cache(maxsize=1)
def code_hash() -> str:
    """SHA-256 (hex) of the computing code's source files, names and contents; once per process."""
    h = hashlib.sha256()
    for name, path in code_files():
        data = path.read_bytes()
        h.update(f"{name}\0{len(data)}\0".encode())
        h.update(data)
    return h.hexdigest()


def canonical(spec: "ScanSpec") -> dict[str, Any]:
    """What a request computes, independent of how it was written: the kind, every fixed
    parameter (defaults filled in), each axis in order with its values (as the float64 bytes'
    SHA-256: ``{start, stop, num}`` and the same ``values`` are one axis), and every option
    resolved (defaults filled in) but those that change nothing stored (``fresh``), and the
    kind's own inputs as checked (a continuation's seeds: a seed naming a finished job names it
    by id, and a successful job's result never changes).

    ``chunk_points`` stays in: it fixes the store's chunks, which a served store keeps."""
    axes = [[name, int(len(values)), hashlib.sha256(np.ascontiguousarray(values, dtype=np.float64).tobytes()).hexdigest()]
            for name, values in spec.axes.items()]
    options = {k: v for k, v in spec.options.items() if k not in PRESENTATION_OPTIONS}
    return {"kind": spec.kind, "params": spec.fixed, "axes": axes, "options": options, "inputs": spec.kind_inputs}


def cache_key(spec: "ScanSpec") -> str:
    """The job's result-cache key: SHA-256 (hex) of its canonical request, the code hash and the
    numeric libraries' versions."""
    doc = json.dumps({"code": code_hash(), "versions": runtime_versions(), "request": canonical(spec)},
                     sort_keys=True, allow_nan=False)
    return hashlib.sha256(doc.encode()).hexdigest()


def wants_fresh(spec: "ScanSpec") -> bool:
    return bool(spec.options.get("fresh"))


def serve_from_cache(ledger: "Ledger", store_of, spec: "ScanSpec", key: str, job_id: str,
                     presentation: dict[str, Any] | None = None, *, owner: str | None = None,
                     reader: str | None = None) -> "Job | None":
    """Create job ``job_id`` of ``owner`` from the stored result of the newest successful job of
    ``key`` that ``reader`` may be served from (None: any; the module's first DESIGN CHOICE);
    None (nothing created, nothing left behind) when there is none or it could not be used.

    ``store_of(job_id) -> JobStore``. The new store is made before the ledger row, and the row
    only if the old job is still successful in that same transaction
    (:meth:`~service.ledger.Ledger.create_served`): a dismissal removes a store only after the
    ledger says dismissed, so a copy recorded here was made while the old store was whole.
    """
    source = ledger.find_cached(key, reader=reader)
    if source is None:
        return None
    target: "JobStore" = store_of(job_id)
    served_at = _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")
    attrs = {
        "job_id": job_id,
        "served_from": source.id,
        "request": spec.dumps(),
        "options": json.dumps(spec.options, sort_keys=True),
    }
    try:
        target.link_result_from(store_of(source.id), attrs,
                                history=f"{served_at} served to job {job_id} from the stored result of job {source.id}")
    except Exception:  # noqa: BLE001  (dismissed meanwhile, or unreadable: computed instead)
        log.warning("job %s: serving the stored result of job %s failed; computing it", job_id, source.id, exc_info=True)
        _discard(target)
        return None
    job = ledger.create_served(job_id, spec.kind, spec.to_json(), _n_tasks(spec), cache_key=key,
                               served_from=source.id, presentation=presentation, levels=source.levels, owner=owner)
    if job is None:  # the old job was dismissed while its store was linked: the copy may lack files
        log.info("job %s: job %s was dismissed while its result was being served; computing it", job_id, source.id)
        _discard(target)
        return None
    log.info("job %s: served from the stored result of job %s", job_id, source.id)
    return job


def _n_tasks(spec: "ScanSpec") -> int:
    return plan(spec).n_tasks


def _discard(store: "JobStore") -> None:
    try:
        store.remove_all()
    except Exception:  # noqa: BLE001  (leftover files are only space)
        log.exception("job %s: removing a partial copy failed", store.job_id)
