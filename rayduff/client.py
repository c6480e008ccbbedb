"""The Python client of the rayduff HTTP API (OGC API – Processes shaped): :class:`Client` and :class:`Job`.

    >>> import rayduff
    >>> client = rayduff.Client("http://127.0.0.1:8000")
    >>> job = client.submit("bifurcation", params={"Omega": 1.0},
    ...                     axes={"F": (0, 30, 600)}, periods=200)
    >>> job.wait(progress=True)
    >>> ds = job.dataset()          # xarray over HTTP (the job's zarr store)
    >>> png = job.plot()            # the server's PNG
    >>> orbit = client.run("trajectory", params={"F": 0.5}, periods=300)  # small: answered at once
    >>> orbit.explore()             # its web page, in the browser

Every non-2xx answer raises :class:`~rayduff.errors.ProblemError`, which carries the server's
RFC 7807 problem detail (``type``, ``title``, ``status``, ``detail`` and any extension members).
A 429 (the service's queue is full) or 503 (unavailable) answer is retried after its
``Retry-After``, a bounded number of times (``Client(retries=, retry_wait=)``), then raises
:class:`~rayduff.errors.ServerBusy`, a ``ProblemError`` that says what to do; a connection
refused (the API restarting) and a proxy's 502/504 are retried with backoff too
(:mod:`rayduff.retrying`), so ``Job.wait()`` rides out a restart.
A job that ends failed or dismissed while being waited on raises ``JobFailed``;
``Job.dataset()`` of a job not finished raises ``JobNotFinished`` (``partial=True``
gives what is computed so far, the rest missing).
"""

from __future__ import annotations

import logging
import os
import sys
import time
import webbrowser
from typing import Any, Mapping
from urllib.parse import urljoin, urlsplit

import httpx

from worker.status import TERMINAL

from .errors import JobFailed, JobNotFinished, ProblemError, RayduffError, ServerBusy, problem_of
from .parsing import axis_spec
from .retrying import RETRY_STATUSES, retry_after, retry_for, retrying_transport

__all__ = ["Client", "Job", "DEFAULT_URL", "DEFAULT_RUN_WAIT", "JOB_PAGE", "RETRY_STATUSES", "default_url", "retry_after"]

#: The server a client talks to when none is named: ``$RAYDUFF_URL`` or the local default.
DEFAULT_URL = "http://127.0.0.1:8000"


#: Retries of one request (429/503 answers; 502/504 and broken connections where it may be
#: repeated; connections refused: rayduff.retrying), and the most seconds spent waiting for them.
#: DESIGN CHOICE: the service answers 429 with ``Retry-After: 10`` past its queue limit
#: (service/routes/processes.py), and an API restart (its dask cluster started first) is down for
#: tens of seconds; 10 retries within 2 minutes (waits 1, 2, 4 ... 30 s) ride out either and still
#: give a script a clear error, not a hang, when the server stays away.
DEFAULT_RETRIES = 10
DEFAULT_RETRY_WAIT = 120.0

#: Seconds :meth:`Client.run` asks the server to hold a small job's answer (``Prefer: wait``).
#: DESIGN CHOICE: 30 s, the server's default cap (``sync_max_wait``): a small job of seconds
#: comes back in its one request; a longer one is followed by long-polled status requests anyway.
DEFAULT_RUN_WAIT = 30

#: Where a job's web page is, below the server's URL: the page at ``/`` (``?f=html``: asked for
#: explicitly, whatever the browser's Accept), the job in the fragment its script routes on
#: (service/static/app.js, ``route``).
JOB_PAGE = "?f=html#/jobs/{id}"

log = logging.getLogger("rayduff.client")


def default_url() -> str:
    return os.environ.get("RAYDUFF_URL", DEFAULT_URL)



class Client:
    """A connection to one rayduff server. Usable as a context manager."""

    def __init__(self, url: str | None = None, *, token: str | None = None, timeout: float = 30.0,
                 transport: httpx.BaseTransport | None = None, retries: int = DEFAULT_RETRIES,
                 retry_wait: float = DEFAULT_RETRY_WAIT):
        """``retries``: how often one request is tried again (0: never; what is retried:
        :mod:`rayduff.retrying`); ``retry_wait``: the most seconds spent waiting between its
        tries, in all (a ``Retry-After`` longer than what is left is cut to it)."""
        if int(retries) < 0 or not float(retry_wait) >= 0:
            raise ValueError(f"retries, retry_wait: must be >= 0, got {retries!r}, {retry_wait!r}")
        self.retries = int(retries)
        self.retry_wait = float(retry_wait)
        self.url = (url or default_url()).rstrip("/") + "/"
        token = token if token is not None else os.environ.get("RAYDUFF_TOKEN") or None
        #: headers every request carries (the bearer token of a server started with --token)
        self.headers = {"Authorization": f"Bearer {token}"} if token else {}
        self._http = httpx.Client(base_url=self.url, timeout=timeout, transport=retrying_transport(transport),
                                  follow_redirects=True, headers=self.headers)

    # plumbing
    def close(self) -> None:
        self._http.close()

    def __enter__(self) -> "Client":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"Client({self.url.rstrip('/')!r})"

    def absolute(self, href: str) -> str:
        """``href`` (absolute, or relative to the server) as an absolute URL."""
        return urljoin(self.url, href)

    def request(self, method: str, path: str, **kw) -> httpx.Response:
        """Send one request; raise :class:`ProblemError` for a non-2xx answer. What failed in
        passing is tried again (:mod:`rayduff.retrying`: at most ``retries`` times, waiting at
        most ``retry_wait`` seconds in all); a 429 or 503 still answered then raises
        :class:`ServerBusy`."""
        target = path.lstrip("/") if not path.startswith("http") else path
        policy = retry_for(method, retries=self.retries, retry_wait=self.retry_wait)
        extensions = {**kw.pop("extensions", {}), "retry": policy}
        try:
            response = self._http.request(method, target, extensions=extensions, **kw)
        except httpx.HTTPError as exc:
            raise RayduffError(f"{method} {self.absolute(path)}: {exc}") from exc
        if response.status_code in RETRY_STATUSES:
            done = response.extensions.get("retry", policy)
            header = response.headers.get("retry-after")
            raise ServerBusy(response.status_code, problem_of(response), method=method, url=str(response.url),
                             tries=done.attempts_made + 1, waited=done.elapsed_sleep,
                             retry_after=retry_after(header, done.attempts_made) if header else None)
        if response.status_code >= 400:
            raise ProblemError(response.status_code, problem_of(response), method=method, url=str(response.url))
        return response

    def get_json(self, path: str, **kw) -> Any:
        return self.request("GET", path, **kw).json()

    # the API
    def health(self) -> dict:
        return self.get_json("health")

    def processes(self) -> list[dict]:
        """The scan kinds (summaries from ``GET /processes``)."""
        body = self.get_json("processes")
        return body.get("processes", body) if isinstance(body, dict) else body

    def process(self, kind: str) -> dict:
        """A kind's description: inputs with defaults, bounds, units and descriptions."""
        return self.get_json(f"processes/{kind}")

    def submit(
        self,
        kind: str,
        params: Mapping[str, Any] | None = None,
        axes: Mapping[str, Any] | None = None,
        options: Mapping[str, Any] | None = None,
        *,
        inputs: Mapping[str, Any] | None = None,
        **more_options: Any,
    ) -> "Job":
        """Post a scan. ``axes`` values may be ``(start, stop, num)``, ``"0:30:600"``, a list of
        values or the API's dict form; ``inputs``: the kind's own inputs (a continuation's
        ``parameter``, ``range`` and ``seeds``); keyword arguments are further options."""
        return self._execute(kind, params, axes, options, inputs, more_options)[0]

    def run(
        self,
        kind: str,
        params: Mapping[str, Any] | None = None,
        axes: Mapping[str, Any] | None = None,
        options: Mapping[str, Any] | None = None,
        *,
        inputs: Mapping[str, Any] | None = None,
        wait: int = DEFAULT_RUN_WAIT,
        timeout: float | None = None,
        **more_options: Any,
    ) -> "Job":
        """Run a scan and return its finished :class:`Job` (arguments as :meth:`submit`).

        The request asks ``Prefer: wait=<wait>`` (whole seconds): the server answers a job it
        estimates small with its results as soon as it ends (OGC synchronous execution; the
        server caps the wait), and any other job as :meth:`submit` does, which is then waited
        for (:meth:`Job.wait`, at most ``timeout`` seconds; ``JobFailed`` if it fails)."""
        wait = int(wait)
        if wait < 0:
            raise ValueError(f"wait: must be >= 0 seconds, got {wait!r}")
        job, response = self._execute(kind, params, axes, options, inputs, more_options,
                                      headers={"Prefer": f"wait={wait}"},
                                      timeout=httpx.Timeout(max(self._http.timeout.read or 0.0, wait + 30.0)))
        if response.status_code == 201:
            job.wait(timeout=timeout)
        else:  # answered with its results: it ended successful (a failure is a problem, raised above)
            job.status()
        return job

    def _execute(self, kind, params, axes, options, inputs, more_options, **kw) -> tuple["Job", httpx.Response]:
        """POST the execute request of :meth:`submit`; the job it created, and the answer."""
        inputs = {**dict(inputs or {}), "params": dict(params or {})}
        if axes:
            inputs["axes"] = {name: axis_spec(spec, name) for name, spec in axes.items()}
        opts = {**dict(options or {}), **more_options}
        if opts:
            inputs["options"] = opts
        response = self.request("POST", f"processes/{kind}/execution", json={"inputs": inputs}, **kw)
        info = response.json() if response.status_code == 201 and response.content else {}
        job_id = info.get("jobID")
        if not job_id:
            location = response.headers.get("location", "")
            job_id = location.rstrip("/").rsplit("/", 1)[-1]
        if not job_id:
            raise RayduffError(f"the server accepted the job but named no jobID: {info!r}")
        return Job(self, job_id, info=info), response

    def job(self, job_id: str) -> "Job":
        return Job(self, job_id)

    def jobs(self, status: str | None = None, kind: str | None = None, limit: int | None = None, *,
             page_size: int | None = None, **query) -> list[dict]:
        """statusInfo of the jobs the server lists (every page: its ``next`` links are
        followed), newest first as it orders them; at most ``limit`` of them.

        ``page_size``: jobs asked for per page (default: the server's, or ``limit``).
        A job listed on two pages (jobs submitted meanwhile shift the pages) is kept once."""
        if limit is not None and int(limit) < 1:
            raise ValueError(f"limit: must be >= 1, got {limit!r}")
        per_page = page_size if page_size is not None else (min(int(limit), 1000) if limit is not None else None)
        q = {"status": status, "processID": kind, "kind": kind, "limit": per_page, **query}
        target, params = "jobs", {k: v for k, v in q.items() if v is not None}
        jobs: list[dict] = []
        seen_jobs: set = set()
        seen_pages: set[str] = set()
        while True:
            body = self.get_json(target, params=params)
            page = body.get("jobs", []) if isinstance(body, dict) else list(body)
            for info in page:
                key = info.get("jobID")
                if key is None or key not in seen_jobs:
                    seen_jobs.add(key)
                    jobs.append(info)
            if limit is not None and len(jobs) >= limit:
                break
            links = (body.get("links") if isinstance(body, dict) else None) or []
            nxt = next((link["href"] for link in links
                        if isinstance(link, Mapping) and link.get("rel") == "next" and link.get("href")), None)
            if not page or not nxt:
                break
            nxt = self.absolute(nxt)
            if nxt in seen_pages:  # a server that links a page to itself: stop, not loop
                break
            if urlsplit(nxt)[:2] != urlsplit(self.url)[:2]:  # never send the token elsewhere
                raise RayduffError(f"GET {self.url}jobs: its next page {nxt} is on another server; not followed")
            seen_pages.add(nxt)
            target, params = nxt, None
        # the same filters applied here too, whichever of them the server honours
        if status is not None:
            jobs = [j for j in jobs if j.get("status") == status]
        if kind is not None:
            jobs = [j for j in jobs if j.get("processID") == kind]
        return jobs[:limit] if limit is not None else jobs


class Job:
    """One job on a server: ``status``, ``wait``, ``results``, ``dataset``, ``plot``, ``cancel``."""

    def __init__(self, client: Client, job_id: str, info: Mapping[str, Any] | None = None):
        self.client = client
        self.id = str(job_id)
        self.info: dict = dict(info or {})

    def __repr__(self) -> str:
        return f"Job({self.id!r}, status={self.info.get('status')!r})"

    @property
    def url(self) -> str:
        return self.client.absolute(f"jobs/{self.id}")

    @property
    def page_url(self) -> str:
        """The job's web page (:data:`JOB_PAGE`)."""
        return self.client.absolute(JOB_PAGE.format(id=self.id))

    def explore(self, open: bool = True) -> str:  # noqa: A002  (the keyword the API documents)
        """Open the job's web page in the user's browser (the standard library's ``webbrowser``)
        unless ``open`` is false; return its URL either way."""
        url = self.page_url
        if open:
            webbrowser.open(url)
        return url

    @property
    def zarr_url(self) -> str:
        return self.client.absolute(f"jobs/{self.id}/zarr")

    @property
    def plot_url(self) -> str:
        return self.client.absolute(f"jobs/{self.id}/plot.png")

    @property
    def kind(self) -> str | None:
        return (self.info or self.status()).get("processID")

    def status(self, wait: float = 0.0) -> dict:
        """The job's statusInfo (also kept in ``self.info``). With ``wait`` > 0 (seconds, at most
        60) the server holds the answer until the job has ended or ``wait`` has passed."""
        kw: dict[str, Any] = {}
        if wait > 0:
            wait = min(float(wait), 60.0)
            kw = {"params": {"wait": f"{wait:.3f}"}, "timeout": httpx.Timeout(wait + 30.0)}
        self.info = self.client.get_json(f"jobs/{self.id}", **kw)
        return self.info

    def wait(self, progress: bool = False, *, poll: float = 0.25, timeout: float | None = None, file=None) -> dict:
        """Wait until the job ends; return its statusInfo, or raise :class:`JobFailed` if it failed
        or was dismissed, ``TimeoutError`` after ``timeout`` seconds. ``progress`` shows a tqdm bar.

        Each status request asks the server to hold it until the job ends (``?wait=``: 20 s at a
        time, 1 s with a progress bar), so the end is seen at once and nothing polls meanwhile;
        ``poll`` (seconds) is the longest pause between requests a server answers at once."""
        bar = None
        if progress:
            from tqdm import tqdm

            bar = tqdm(total=100, desc=self.id[:12], unit="%", file=file or sys.stderr,
                       bar_format="{desc} {percentage:3.0f}%|{bar}| {elapsed}")
        deadline = None if timeout is None else time.monotonic() + timeout
        delay = min(poll, 0.05)
        try:
            while True:
                hold = 1.0 if bar is not None else 20.0
                if deadline is not None:
                    hold = max(0.0, min(hold, deadline - time.monotonic()))
                asked = time.monotonic()
                info = self.status(wait=hold)
                if bar is not None:
                    pct = float(info.get("progress") or 0)
                    if info.get("status") == "successful":
                        pct = 100.0
                    bar.n = max(0.0, min(100.0, pct))
                    bar.set_description_str(f"{self.id[:12]} {str(info.get('status')):<10}", refresh=False)
                    bar.refresh()
                if info.get("status") in TERMINAL:
                    break
                if deadline is not None and time.monotonic() > deadline:
                    raise TimeoutError(f"job {self.id} still {info.get('status')} after {timeout} s")
                if time.monotonic() - asked < hold / 2:  # answered at once: a server that does not hold
                    time.sleep(delay)
                    delay = min(poll, delay * 1.5)
        finally:
            if bar is not None:
                bar.close()
        if info.get("status") != "successful":
            raise JobFailed(info)
        return info

    def results(self) -> dict:
        """``GET /jobs/{id}/results``: links to the store, the NetCDF download and the plot."""
        return self.client.get_json(f"jobs/{self.id}/results")

    def links(self) -> list[dict]:
        """Every link of the statusInfo and of the results document (absolute hrefs)."""
        out = []
        docs = [self.info or self.status()]
        try:
            docs.append(self.results())
        except ProblemError:
            pass
        for doc in docs:
            for link in _iter_links(doc):
                out.append({**link, "href": self.client.absolute(link["href"])})
        return out

    def dataset(self, partial: bool = False, **open_kw) -> "xarray.Dataset":  # noqa: F821
        """The job's result as an xarray Dataset, read lazily over HTTP from its zarr store.

        A job not finished raises :class:`JobNotFinished` (accepted or running) or
        :class:`JobFailed` (failed, dismissed), unless ``partial``: then the store as it is
        now, every point not computed yet missing (NaN; with ``mask_and_scale=False`` its
        variable's ``_FillValue`` instead), and ``attrs["job_status"]`` saying it is not a
        finished result (``"running"``, or ``"failed"``). ``open_kw`` go to ``xr.open_zarr``."""
        import xarray as xr

        info = self.status()
        status = info.get("status")
        if status == "dismissed":
            raise JobFailed(info, "its store was removed")
        if status != "successful" and not partial:
            if status == "failed":
                raise JobFailed(info, "job.dataset(partial=True) gives the points it computed")
            raise JobNotFinished(info)
        open_kw.setdefault("consolidated", True)
        if self.client.headers:
            open_kw.setdefault("storage_options", {"client_kwargs": {"headers": dict(self.client.headers)}})
        try:
            ds = xr.open_zarr(self.zarr_url, **open_kw)
        except (FileNotFoundError, KeyError) as exc:  # accepted: its template is not written yet
            if status == "successful":
                raise
            raise JobNotFinished({**info, "status": f"{status}, with no store yet"}) from exc
        stored = ds.attrs.get("job_status")
        if not partial and stored is not None and stored != "successful":  # the store has the last word
            raise JobNotFinished({**info, "status": f"{status}, but its store says {stored}"})
        return ds

    def plot(self, path: str | os.PathLike | None = None, *, overlay: "str | Job | None" = None) -> bytes:
        """The server's PNG of the result (with ``overlay``, a job id or :class:`Job`, drawn over
        it: a continuation's branches, a bifurcation_curve's curves); also written to ``path``."""
        query = {"params": {"overlay": getattr(overlay, "id", overlay)}} if overlay is not None else {}
        data = self.client.request("GET", f"jobs/{self.id}/plot.png", **query).content
        if path is not None:
            with open(path, "wb") as fh:
                fh.write(data)
        return data

    def download(self, path: str | os.PathLike) -> str:
        """Save the result as NetCDF: the server's download if it links one, else converted here."""
        href = None
        for link in _iter_links(self.results()):
            t = (link.get("type") or "").lower()
            if "netcdf" in t or link["href"].split("?")[0].endswith(".nc"):
                href = link["href"]
                break
        if href is not None:
            with self.client._http.stream("GET", self.client.absolute(href)) as response:
                if response.status_code >= 400:
                    response.read()
                    raise ProblemError(response.status_code, problem_of(response), method="GET", url=str(response.url))
                with open(path, "wb") as fh:
                    for chunk in response.iter_bytes():
                        fh.write(chunk)
        else:
            ds = self.dataset()
            ds.load().to_netcdf(path, engine="h5netcdf")
        return os.fspath(path)

    def cancel(self) -> dict:
        """``DELETE /jobs/{id}``: dismiss the job (its store is removed)."""
        response = self.client.request("DELETE", f"jobs/{self.id}")
        try:
            self.info = response.json()
        except ValueError:
            self.info = {"jobID": self.id, "status": "dismissed"}
        return self.info


def _iter_links(doc: Any):
    """Links of an OGC document: its ``links`` list, or, for a results document, any
    ``{"href": ...}`` value among its members."""
    if not isinstance(doc, Mapping):
        return
    for link in doc.get("links") or []:
        if isinstance(link, Mapping) and link.get("href"):
            yield dict(link)
    for key, value in doc.items():
        if key == "links":
            continue
        if isinstance(value, Mapping) and value.get("href"):
            yield {"rel": key, **value}
