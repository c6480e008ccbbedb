"""``GET /model``: the oscillator itself, its equation and every parameter with default, unit and symbol.

Derived from :mod:`rayduff_kernels.model` (the one source of truth). Part of the public API, so
the web page, a generic client or a notebook labels its axes from the same document.
"""

from __future__ import annotations

from fastapi import APIRouter

from rayduff_kernels.model import EQUATION, INITIAL_CONDITIONS, PARAMETERS

__all__ = ["router", "model_document"]

router = APIRouter(tags=["model"])


def _row(p) -> dict:
    return {"name": p.name, "default": p.default, "description": p.description, "long_name": p.long_name,
            "symbol": p.symbol, "unit": p.unit, "positive": p.positive}


def model_document() -> dict:
    """The equation (plain text) and the parameters and initial conditions, in the kernels' order."""
    return {"equation": EQUATION, "parameters": [_row(p) for p in PARAMETERS],
            "initial_conditions": [_row(p) for p in INITIAL_CONDITIONS]}


@router.get("/model", summary="the oscillator: its equation and every parameter (default, unit, symbol)")
def model() -> dict:
    return model_document()
