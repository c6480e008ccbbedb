"""``create_app(settings)``: the FastAPI application of the scan service.

The app's lifespan starts the :class:`~service.executor.Executor` (dask cluster or
client, resuming unfinished jobs) before the first request is served and stops it at
shutdown. Route groups live in :mod:`service.routes` (the JSON landing page at ``/`` among them);
the web page's assets (``service.web``) are included when it is there, and ``/`` serves the
page itself to browsers.
"""

from __future__ import annotations

import asyncio
import logging
from contextlib import asynccontextmanager

from fastapi import FastAPI

from service import log_redaction, problems
from service.auth import BearerAuth, document_bearer
from service.config import Settings
from service.executor import Executor
from service.ledger import Ledger
from service.limits import BodyLimit
from service.rate_limit import SubmitRateLimit
from service.routes import ROUTERS
from service.routes.common import State
from service.routes.processes import VERSION
from service.trusted_hosts import TrustedHosts
from service.sessions import Sessions
from service.users import Directory

try:  # the web page (another module's); the API works without it
    from service.web import router as web_router
except ImportError:
    web_router = None

__all__ = ["create_app", "CONFORMANCE"]

log = logging.getLogger("rayduff.service")

DESCRIPTION = (
    "Distributed parameter scans of the modified Rayleigh-Duffing oscillator, an OGC API - Processes "
    "Part 1: Core 1.0 server (conformance classes core, json, job-list, dismiss). Submit a scan with POST "
    "/processes/{kind}/execution, follow it at /jobs/{jobID}, read the result as a zarr store at "
    "/jobs/{jobID}/zarr. A request identical to an earlier successful one is served from its stored result."
)

#: The OGC API - Processes 1.0 conformance classes this server claims (tests/test_ogc_*.py test
#: every requirement of each).
CONFORMANCE = [
    "http://www.opengis.net/spec/ogcapi-processes-1/1.0/conf/core",
    "http://www.opengis.net/spec/ogcapi-processes-1/1.0/conf/json",
    "http://www.opengis.net/spec/ogcapi-processes-1/1.0/conf/job-list",
    "http://www.opengis.net/spec/ogcapi-processes-1/1.0/conf/dismiss",
]


def create_app(settings: Settings | None = None, *, executor: Executor | None = None) -> FastAPI:
    """The application; nothing starts until its lifespan runs (uvicorn does that)."""
    settings = settings or Settings.from_env()
    ledger = Ledger(settings.ledger_path)
    executor = executor or Executor(settings, ledger)

    @asynccontextmanager
    async def lifespan(app: FastAPI):
        await asyncio.to_thread(executor.start)
        log.info("rayduff %s: ledger %s, stores %s, workers %s", VERSION, settings.ledger_path, settings.stores,
                 ", ".join(executor.workers()) or "none yet")
        try:
            yield
        finally:
            app.state.rayduff.events.close()
            await asyncio.to_thread(executor.stop)

    app = FastAPI(title="rayduff", version=VERSION, description=DESCRIPTION, lifespan=lifespan)
    directory = Directory(settings.users_file, settings.token.get_secret_value() if settings.token else None)
    sessions = Sessions(settings.session_ttl)
    app.state.rayduff = State(settings=settings, ledger=ledger, executor=executor, directory=directory,
                              sessions=sessions)
    ledger.add_listener(app.state.rayduff.events.notify)
    problems.install(app)
    log_redaction.install()
    app.add_middleware(BodyLimit, max_bytes=settings.max_request_bytes)
    if directory.enabled:
        # DESIGN CHOICE: a shared server's only (one without users is one person's, on loopback).
        # Added before the authentication, so it runs inside it and counts by the request's user
        app.add_middleware(SubmitRateLimit, rate_per_minute=settings.submit_rate, burst=settings.submit_burst)
    # outermost: nothing is read or routed for a request without a token (and, without any
    # authentication, it names every request's user: the local admin)
    app.add_middleware(BearerAuth, directory=directory, sessions=sessions)
    if directory.enabled:
        document_bearer(app)
    if settings.trusted_host_list is not None:  # outermost: a request for another host is answered by nothing else
        app.add_middleware(TrustedHosts, allowed_hosts=settings.trusted_host_list)
    for router in ROUTERS:
        app.include_router(router)

    @app.get("/conformance", tags=["processes"], summary="OGC conformance classes")
    def conformance() -> dict:
        return {"conformsTo": list(CONFORMANCE)}

    if web_router is None:
        log.info("service.web not available; no web page")
    else:
        app.include_router(web_router)
    return app
