"""``GET /health``: the service, its ledger, the dask workers it sees and their kernels.

It answers as soon as the API is up: while the workers compile their kernels (a fresh
checkout) it says ``"kernels": "warming"`` with each worker's stage, and ``status`` stays
``ok``: a job submitted meanwhile is accepted and runs once its kernels are there."""

from __future__ import annotations

from fastapi import APIRouter, Request
from fastapi.responses import JSONResponse

from service.kernel_warmup import overall
from service.schemas import Health

from .common import state
from .processes import VERSION

__all__ = ["router"]

router = APIRouter(tags=["health"])


@router.get("/health", response_model=Health, summary="service, ledger and workers",
            responses={503: {"model": Health, "description": "degraded"}})
def health(request: Request):
    st = state(request)
    detail = []
    try:
        ledger_ok = st.ledger.ping()
        active = st.ledger.count_active()
    except Exception as exc:  # noqa: BLE001
        ledger_ok, active = False, 0
        detail.append(f"ledger: {exc}")
    try:
        workers = st.executor.workers()
    except Exception as exc:  # noqa: BLE001
        workers = {}
        detail.append(f"dask: {exc}")
    try:
        warmup = st.executor.kernels() if workers else {}
    except Exception as exc:  # noqa: BLE001
        warmup = {}
        detail.append(f"kernels: {exc}")
    kernels = overall(warmup)
    if kernels == "failed":
        detail.append("kernel warm-up failed: " + "; ".join(
            f"{w}: {s['error']}" for w, s in sorted(warmup.items()) if s["state"] == "failed"))
    # an adaptive cluster with no minimum has no workers while no work is queued: by design, not degraded
    idle_by_design = st.settings.adapt_maximum is not None and not st.settings.adapt_minimum and "dask" not in " ".join(detail)
    ok = ledger_ok and (bool(workers) or idle_by_design) and st.executor.ready.is_set()
    if not workers:
        detail.append("no dask workers" + (" (adaptive: started when work is queued)" if idle_by_design else ""))
    body = Health(
        status="ok" if ok else "degraded", version=VERSION, ledger="ok" if ledger_ok else "error",
        scheduler=st.executor.scheduler_address(), workers=len(workers), worker_addresses=sorted(workers),
        jobs_active=active, kernels=kernels, warmup=warmup, detail="; ".join(detail) or None,
        sign_in=st.directory is not None and st.directory.enabled,
    )
    return JSONResponse(body.model_dump(), status_code=200 if ok else 503)
