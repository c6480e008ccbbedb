"""Reading scans written as text: axes (``F=0:30:600``, ``F=5,10,15``), values and ``name=value`` pairs."""

from __future__ import annotations

import json
from typing import Any, Iterable, Mapping

__all__ = ["parse_value", "parse_axis", "axis_spec", "parse_assignments"]


def parse_value(text: str) -> Any:
    """``"3"`` → 3, ``"0.5"`` → 0.5, ``"1/3"`` → 0.333…, ``"true"`` → True, JSON, else the string."""
    s = text.strip()
    low = s.lower()
    if low in ("true", "false"):
        return low == "true"
    try:
        return int(s)
    except ValueError:
        pass
    try:
        return float(s)
    except ValueError:
        pass
    if "/" in s:
        num, _, den = s.partition("/")
        try:
            return float(num) / float(den)
        except (ValueError, ZeroDivisionError):
            pass
    if s[:1] in "[{\"":
        try:
            return json.loads(s)
        except ValueError:
            pass
    return s


def _number(text: str, what: str) -> float:
    value = parse_value(text)
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f"{what}: {text!r} is not a number")
    return value


def parse_axis(text: str) -> tuple[str, dict]:
    """``"F=0:30:600"`` → ``("F", {"start": 0, "stop": 30, "num": 600})``;
    ``"F=5,10,15"`` → ``("F", {"values": [5, 10, 15]})``."""
    name, sep, spec = text.partition("=")
    name = name.strip()
    if not sep or not name:
        raise ValueError(f"axis {text!r}: expected NAME=START:STOP:NUM or NAME=V1,V2,...")
    return name, axis_spec(spec.strip(), name)


def axis_spec(spec: Any, name: str = "axis") -> dict:
    """Normalise an axis given as ``"0:30:600"``, ``"5,10"``, ``(start, stop, num)``, a list of
    values, or already a dict, to the API's ``{start, stop, num}`` / ``{values}`` form."""
    if isinstance(spec, Mapping):
        return dict(spec)
    if isinstance(spec, str):
        if ":" in spec:
            parts = spec.split(":")
            if len(parts) != 3:
                raise ValueError(f"{name!r}: expected START:STOP:NUM, got {spec!r}")
            start, stop = (_number(p, repr(name)) for p in parts[:2])
            num = parse_value(parts[2])
            if not isinstance(num, int) or isinstance(num, bool):
                raise ValueError(f"{name!r}: NUM must be an integer, got {parts[2]!r}")
            return {"start": start, "stop": stop, "num": num}
        return {"values": [_number(p, repr(name)) for p in spec.split(",") if p.strip()]}
    if isinstance(spec, tuple) and len(spec) == 3:
        start, stop, num = spec
        return {"start": start, "stop": stop, "num": int(num)}
    if hasattr(spec, "tolist"):
        spec = spec.tolist()
    if isinstance(spec, Iterable):
        return {"values": [float(v) for v in spec]}
    raise ValueError(f"{name!r}: cannot read an axis from {spec!r}")


def parse_assignments(items: Iterable[str], what: str = "parameter") -> dict[str, Any]:
    """``["F=5", "Omega=1/3"]`` → ``{"F": 5, "Omega": 0.333…}``."""
    out: dict[str, Any] = {}
    for item in items:
        name, sep, value = item.partition("=")
        if not sep or not name.strip():
            raise ValueError(f"{what} {item!r}: expected NAME=VALUE")
        out[name.strip()] = parse_value(value)
    return out
