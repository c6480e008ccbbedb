"""The API's route groups, one module each; :data:`ROUTERS` is what the app includes, in order."""

from __future__ import annotations

from . import data, health, jobs, landing, model, processes, results, sharing, sign_in

ROUTERS = (landing.router, model.router, processes.router, jobs.router, sharing.router, results.router, data.router,
           health.router, sign_in.router)

__all__ = ["ROUTERS"]
