"""Where a job's files live, and the only code that reads or writes them.

A data root is a local path or any fsspec URL (``s3://bucket/prefix``, ``memory://x``);
under it every job has one folder::

    {root}/{job_id}/result.zarr/          the zarr v3 store (consolidated metadata)
    {root}/{job_id}/chunks/{i}/{run}.json one record per completed computation of task i
    {root}/{job_id}/checks/{k}.npz        the half-step outcomes of check part k (worker.checks)
    {root}/{job_id}/parts/{i}.npz         what chunk task i found for a stage task to read (an
                                          attractor catalogue, worker.kind_support.job_attractors), not a result
    {root}/{job_id}/dismissed             present once the job was dismissed

The template (:meth:`JobStore.write_template`) writes metadata and coordinates only; every
task writes its own region with explicit slices from numpy arrays
(:meth:`JobStore.write_region`, the kind's marker variable last) and then its chunk record
(:meth:`JobStore.mark_done`). The chunk records let a restarted service know what finished
while it was down, and prove that no chunk was computed twice (one record per computation).
Readers of ``result.zarr`` alone (xarray over HTTP) need no records: a point not computed
yet reads as its variables' fill value (missing), and the global attribute ``job_status``
says ``"running"`` until the job ends (:meth:`JobStore.mark_finished`).
"""

from __future__ import annotations

import json
import re
import warnings
from concurrent.futures import ThreadPoolExecutor
from typing import Any, Mapping

import fsspec
import numpy as np
import zarr
from zarr.storage import FsspecStore, LocalStore

__all__ = ["JobStore", "valid_store_key", "RESULT", "CHUNKS", "CHECKS", "PARTS", "DISMISSED", "JOB_STATUS", "RUNNING"]

RESULT = "result.zarr"
CHUNKS = "chunks"
CHECKS = "checks"
PARTS = "parts"
DISMISSED = "dismissed"

#: The store's global attribute that says whether it is a finished result: :data:`RUNNING` from
#: the template on, ``"successful"`` or ``"failed"`` once its job ended (:meth:`JobStore.mark_finished`).
JOB_STATUS = "job_status"
RUNNING = "running"

#: Threads writing a chunk's variables at once (a kind has at most a dozen variables).
_WRITE_THREADS = 16

_SEGMENT = re.compile(r"^[A-Za-z0-9_.\-]+$")


def valid_store_key(key: str) -> bool:
    """True for a relative key inside a store: plain segments, no ``.``/``..``, no empty part."""
    if not key or len(key) > 512 or key.startswith("/") or "\\" in key:
        return False
    return all(_SEGMENT.match(p) and p not in (".", "..") for p in key.split("/"))


def _is_local(protocol) -> bool:
    protocols = (protocol,) if isinstance(protocol, str) else tuple(protocol)
    return any(p in ("file", "local") for p in protocols)


class JobStore:
    """The files of one job under a data root (local path or fsspec URL)."""

    def __init__(self, root: str, job_id: str, storage_options: Mapping[str, Any] | None = None):
        if not valid_store_key(job_id) or "/" in job_id:
            raise ValueError(f"job_id: not a valid job id: {job_id!r}")
        self.root = str(root)
        self.job_id = job_id
        self.storage_options = dict(storage_options or {})
        if "://" in self.root and not self.root.startswith("file://"):
            # object stores: no listings cache, so a dismissal or a chunk record written by another
            # process is seen at once (a cached listing of the job folder would hide it)
            self.storage_options.setdefault("use_listings_cache", False)
        self.fs, root_path = fsspec.core.url_to_fs(self.root, **self.storage_options)
        self.local = _is_local(self.fs.protocol)
        self.path = f"{root_path.rstrip('/')}/{job_id}"
        self.result_path = f"{self.path}/{RESULT}"

    # ------------------------------------------------------------------ zarr
    def zarr_store(self, *, read_only: bool = False):
        """A zarr store object rooted at this job's ``result.zarr``."""
        if self.local:
            return LocalStore(self.result_path, read_only=read_only)
        url = self.fs.unstrip_protocol(self.result_path)
        return FsspecStore.from_url(url, storage_options=self.storage_options, read_only=read_only)

    def write_template(self, dataset) -> None:
        """Write ``dataset`` (dask-backed data variables) as metadata and coordinates only, each
        variable in the zarr chunks of its ``encoding["chunks"]`` (else its dask chunks).

        Replaces the result stored for the job (a template is only rewritten before any chunk
        of it counts as done). Chunk and check records are left as they are: whoever rewrites a
        template removes the old ones first (:meth:`remove_chunk_records`), before any task of
        the new start can write one (check tasks need no template and may already be running).
        """
        if self.local:
            self.fs.makedirs(self.result_path, exist_ok=True)
        encoding = {}
        for name, var in dataset.data_vars.items():
            encoding[name] = {"chunks": tuple(var.encoding.get("chunks") or var.data.chunksize)}
            for key in ("fill_value", "_FillValue"):  # the template's reserved "not computed" value
                if key in var.encoding:
                    encoding[name][key] = var.encoding[key]
        with warnings.catch_warnings():
            # consolidated metadata is a zarr-python extension of v3: wanted here (no listing over HTTP)
            warnings.filterwarnings("ignore", message="Consolidated metadata is currently not part")
            dataset.to_zarr(
                self.zarr_store(), mode="w", compute=False, consolidated=True, zarr_format=3, encoding=encoding
            )

    def mark_finished(self, status: str, message: str | None = None, when: str | None = None,
                      attrs: Mapping[str, Any] | None = None) -> None:
        """Rewrite the store's global attributes once its job ended: ``job_status`` (``status``:
        ``"successful"`` or ``"failed"``; ``"running"`` since the template), ``job_finished``
        (ISO time), ``job_message`` (the reason of a failure), a line of ``history``, and
        ``attrs`` (what the job's kind adds at its end: a refined map's computed fraction).

        The only change to the store's metadata after its template: the root ``zarr.json``,
        which holds the attributes and the consolidated metadata of the arrays, is rewritten
        whole, so both stay consistent (a zarr v3 group's attributes live in its own
        ``zarr.json``; consolidated metadata lists only its members)."""
        import datetime as _dt

        when = when or _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")
        group = self.open_group("r+")
        ended = {**dict(attrs or {}), JOB_STATUS: status, "job_finished": when}
        if message:
            ended["job_message"] = str(message)
        history = str(group.attrs.get("history", ""))
        ended["history"] = (history + "\n" if history else "") + f"{when} job ended {status}"
        group.attrs.update(ended)

    def open_dataset(self):
        """The job's result as a lazy xarray Dataset (consolidated metadata; missing values
        decoded as NaN)."""
        import xarray as xr

        return xr.open_zarr(self.zarr_store(read_only=True), consolidated=True, zarr_format=3)

    def has_template(self) -> bool:
        return self.fs.exists(f"{self.result_path}/zarr.json")

    def open_group(self, mode: str = "r+"):
        return zarr.open_group(self.zarr_store(read_only=mode == "r"), mode=mode, zarr_format=3)

    def write_region(self, arrays: Mapping[str, np.ndarray], regions: Mapping[str, tuple[slice, ...]],
                     last: str | None = None) -> None:
        """Write each array into its variable at the explicit ``regions[name]`` slices; the
        variable ``last`` (the kind's marker) only once every other one is written.

        DESIGN CHOICE: all variables are written concurrently, each from a thread of a small pool
        through zarr's public synchronous API (zarr runs every such call as a coroutine on its own
        event loop, so the writes overlap there): written one by one, each paid its own round
        trip, ~1.5 ms a variable on a local disk and far more on an object store, against a chunk
        computed in ~0.3 s. (zarr's own ``sync`` helper would gather them in one call, but it is
        private: ``zarr.core.sync``.) The marker goes last (one more round trip), so a reader of
        a running job that finds a point's marker present finds all of that point's variables
        written: a chunk is never seen half-written as a result (each zarr chunk is one object,
        put whole)."""
        checked = {}
        for name, data in arrays.items():
            data = np.asarray(data)
            sel = tuple(regions[name])
            expected = tuple(s.stop - s.start for s in sel)
            if data.shape != expected:
                raise ValueError(f"{name}: block has shape {data.shape}, region {expected}")
            checked[name] = (sel, data)
        group = self.open_group("r+")

        def put(name: str) -> None:
            sel, data = checked[name]
            target = group[name]
            target[sel] = data.astype(target.dtype, copy=False)

        first = [name for name in checked if name != last]
        if first:
            with ThreadPoolExecutor(max_workers=min(len(first), _WRITE_THREADS)) as pool:
                list(pool.map(put, first))  # raises the first write's error, if any
        if last in checked:
            put(last)

    def read_region(self, names, sel: tuple[slice, ...]) -> dict[str, np.ndarray]:
        """The values of the variables ``names`` over the slices ``sel``, as stored (a point
        never written reads as its fill value), read concurrently as :meth:`write_region` writes."""
        group = self.open_group("r")

        def get(name: str) -> np.ndarray:
            return np.asarray(group[name][sel])

        names = list(names)
        with ThreadPoolExecutor(max_workers=max(1, min(len(names), _WRITE_THREADS))) as pool:
            return dict(zip(names, pool.map(get, names)))

    def read_whole(self, names) -> dict[str, np.ndarray]:
        """The variables ``names`` whole, as stored (:meth:`read_region` over all of each)."""
        return self.read_region(names, (...,))

    def write_whole(self, arrays: Mapping[str, np.ndarray], last: str | None = None) -> None:
        """Write each array as its variable's whole value, ``last`` after every other one
        (:meth:`write_region`): what a stage task writing job-level results (a reduce) writes."""
        self.write_region(arrays, {k: tuple(slice(0, n) for n in np.shape(a)) for k, a in arrays.items()}, last=last)

    # ------------------------------------------------------------------ check records
    def _check_path(self, part: int) -> str:
        return f"{self.path}/{CHECKS}/{int(part)}.npz"

    def _write_npz(self, folder: str, path: str, arrays: Mapping[str, np.ndarray]) -> None:
        import io

        buf = io.BytesIO()
        np.savez(buf, **{k: np.asarray(v) for k, v in arrays.items()})
        if self.local:
            self.fs.makedirs(f"{self.path}/{folder}", exist_ok=True)
        self.fs.pipe_file(path, buf.getvalue())

    def _read_npz(self, path: str) -> dict[str, np.ndarray]:
        import io

        with np.load(io.BytesIO(self.fs.cat_file(path)), allow_pickle=False) as z:
            return {k: z[k] for k in z.files}

    def write_check(self, part: int, arrays: Mapping[str, np.ndarray]) -> None:
        """Store the half-step outcomes of check part ``part`` (one file, written whole)."""
        self._write_npz(CHECKS, self._check_path(part), arrays)

    def read_check(self, part: int) -> dict[str, np.ndarray]:
        """The arrays :meth:`write_check` stored; ``FileNotFoundError`` if there are none."""
        return self._read_npz(self._check_path(part))

    # ------------------------------------------------------------------ chunk parts (for stage tasks)
    def _part_path(self, chunk: int) -> str:
        return f"{self.path}/{PARTS}/{int(chunk)}.npz"

    def write_part(self, chunk: int, arrays: Mapping[str, np.ndarray]) -> None:
        """Store what chunk task ``chunk`` found for a stage task to read (one file, written
        whole, before the chunk's region and record: a chunk recorded done has its part)."""
        self._write_npz(PARTS, self._part_path(chunk), arrays)

    def read_part(self, chunk: int) -> dict[str, np.ndarray]:
        """The arrays :meth:`write_part` stored; ``FileNotFoundError`` if there are none."""
        return self._read_npz(self._part_path(chunk))

    # ------------------------------------------------------------------ chunk records
    def _chunk_dir(self, chunk: int) -> str:
        return f"{self.path}/{CHUNKS}/{int(chunk)}"

    def mark_done(self, chunk: int, record: Mapping[str, Any]) -> None:
        """Record one completed computation of ``chunk`` (``record`` must hold a unique ``run``)."""
        run = str(record["run"])
        if not valid_store_key(run) or "/" in run:
            raise ValueError(f"run: invalid run id {run!r}")
        d = self._chunk_dir(chunk)
        if self.local:
            self.fs.makedirs(d, exist_ok=True)
        self.fs.pipe_file(f"{d}/{run}.json", json.dumps(dict(record), sort_keys=True).encode())

    def chunk_records(self) -> dict[int, list[dict[str, Any]]]:
        """Every chunk record: chunk index → the records of its computations (usually one)."""
        base = f"{self.path}/{CHUNKS}"
        try:
            files = self.fs.find(base)
        except FileNotFoundError:
            return {}
        out: dict[int, list[dict[str, Any]]] = {}
        for f in sorted(files):
            rel = f[len(base):].strip("/").split("/")
            if len(rel) != 2 or not rel[0].isdigit() or not rel[1].endswith(".json"):
                continue
            try:
                rec = json.loads(self.fs.cat_file(f))
            except (OSError, ValueError):
                continue  # a record being written right now, or torn by a crash: not done
            out.setdefault(int(rel[0]), []).append(rec)
        return out

    def is_done(self, chunk: int) -> bool:
        try:
            return bool(self.fs.find(self._chunk_dir(chunk)))
        except FileNotFoundError:
            return False

    def remove_chunk_records(self) -> None:
        for base in (f"{self.path}/{CHUNKS}", f"{self.path}/{CHECKS}", f"{self.path}/{PARTS}"):
            if self.fs.exists(base):
                self.fs.rm(base, recursive=True)

    # ------------------------------------------------------------------ dismissal
    def mark_dismissed(self) -> None:
        """Write the job's ``dismissed`` marker: its tasks stop at their next block."""
        if self.local:
            self.fs.makedirs(self.path, exist_ok=True)
        self.fs.pipe_file(f"{self.path}/{DISMISSED}", b"dismissed\n")

    def dismiss(self) -> None:
        """Mark the job dismissed (tasks stop at their next block) and remove its store."""
        self.mark_dismissed()
        self.remove_result()

    def is_dismissed(self) -> bool:
        return self.fs.exists(f"{self.path}/{DISMISSED}")

    def remove_result(self) -> None:
        for p in (self.result_path, f"{self.path}/{CHUNKS}", f"{self.path}/{CHECKS}", f"{self.path}/{PARTS}"):
            if self.fs.exists(p):
                self.fs.rm(p, recursive=True)

    def remove_all(self) -> None:
        if self.fs.exists(self.path):
            self.fs.rm(self.path, recursive=True)

    # ------------------------------------------------------------------ result cache
    def link_result_from(self, source: "JobStore", attrs: Mapping[str, Any], *, history: str | None = None) -> None:
        """Make this job's files those of ``source`` (a successful job on the same data root),
        for a request served from its stored result (:mod:`service.result_cache`).

        On a local root every file is hard-linked, so nothing is copied and neither job's
        removal touches the other's files (a file's data goes only with its last link); on an
        fsspec root every file is copied. The dismissed marker is left out, and the store's root
        ``zarr.json`` is written anew (never linked: it differs) with ``attrs`` set in its
        attributes and ``history`` appended to theirs, after every other file, so the store
        opens only once it is whole. Raises if this job has files already or a file of
        ``source`` went missing meanwhile (the caller then removes what was made).
        """
        import os

        if self.fs.exists(self.path):
            raise FileExistsError(f"job_id: job {self.job_id} has files already")
        root_meta = f"{RESULT}/zarr.json"
        files = {f[len(source.path):].strip("/"): f for f in self.fs.find(source.path)}
        if root_meta not in files:
            raise FileNotFoundError(f"{source.result_path}/zarr.json")
        for rel, path in sorted(files.items()):
            if rel in (DISMISSED, root_meta):
                continue
            dest = f"{self.path}/{rel}"
            if self.local:
                os.makedirs(os.path.dirname(dest), exist_ok=True)
                os.link(path, dest)
            else:
                self.fs.cp_file(path, dest)
        meta = json.loads(self.fs.cat_file(files[root_meta]))
        attributes = meta.setdefault("attributes", {})
        attributes.update(attrs)
        if history:
            attributes["history"] = f"{attributes['history']}\n{history}" if attributes.get("history") else history
        if self.local:
            self.fs.makedirs(self.result_path, exist_ok=True)
        self.fs.pipe_file(f"{self.result_path}/zarr.json", json.dumps(meta, indent=2).encode())
