"""The API's route groups, one module each; :data:`ROUTERS` is what the app includes, in order."""

from __future__ import annotations

from . import health, jobs, landing, processes, results

ROUTERS = (landing.router, processes.router, jobs.router, results.router, health.router)

__all__ = ["ROUTERS"]
