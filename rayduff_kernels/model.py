"""The modified Rayleigh–Duffing oscillator: the one source of truth for the model.

    x'' + eps*mu*(1 - x'^2)*x' + eps*beta*x'^2 + eps*k1*x'*x + eps*k2*x'^2*x
        + (gamma + alpha*cos(Omega*t))*x + lambda*x^3 = F*cos(Omega*t)

(Miwadinou, Monwanou, Aïnamon, Chabi Orou, Eq. 1; ``../shared/paper``.)

Every other layer (kernels, scan specifications, HTTP schemas, dataset attributes, plots,
the command line) derives parameter names, defaults, descriptions and units from
:data:`PARAMETERS` and :data:`INITIAL_CONDITIONS`; nothing else repeats them.

All quantities are dimensionless (CF unit string ``"1"``); time is measured in the same
dimensionless units as ``1/Omega``.

DESIGN CHOICE: ``lambda`` is the public name (JSON, xarray, command line) but a Python
keyword, so inside Python code the field is spelled ``lam``; :func:`public_name` and
:func:`python_name` convert, and nowhere else knows about the spelling.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Mapping

import numpy as np

from .validation import InputError, Option, check_array

__all__ = [
    "EQUATION",
    "Parameter",
    "PARAMETERS",
    "INITIAL_CONDITIONS",
    "FIELDS",
    "FIELD_NAMES",
    "DEFAULTS",
    "get_field",
    "public_name",
    "python_name",
    "resolve_fields",
    "forcing_period",
]

EQUATION = (
    "x'' + eps*mu*(1 - x'^2)*x' + eps*beta*x'^2 + eps*k1*x'*x + eps*k2*x'^2*x"
    " + (gamma + alpha*cos(Omega*t))*x + lambda*x^3 = F*cos(Omega*t)"
)


@dataclass(frozen=True)
class Parameter:
    """One named input of the model.

    ``name`` is the public spelling; ``default`` the value used when a request leaves it out
    (the paper's Fig. 7 set for the equation's coefficients, its (x0, v0) = (1, 1) for the
    initial state); ``description`` a sentence for documentation and plot labels; ``symbol``
    a matplotlib mathtext label; ``unit`` a CF unit string; ``positive`` marks parameters
    that must be > 0 (only Omega: the forcing period 2*pi/Omega must exist).
    """

    name: str
    default: float
    description: str
    symbol: str
    unit: str = "1"
    positive: bool = False

    @property
    def long_name(self) -> str:
        return self.description.split(";")[0]

    @property
    def option(self) -> Option:
        """The parameter as an input specification: a finite number, > 0 where ``positive``."""
        return Option(self.name, "number", self.default, self.description,
                      minimum=0 if self.positive else None, exclusive_minimum=self.positive)


PARAMETERS: tuple[Parameter, ...] = (
    Parameter("eps", 1.0, "nonlinear damping control parameter epsilon", r"\epsilon"),
    Parameter(
        "mu", 1e-4,
        "pure cubic (Rayleigh) damping coefficient mu; mu < 0 is the classical self-excited term",
        r"\mu",
    ),
    Parameter("beta", 0.05, "pure quadratic damping coefficient beta", r"\beta"),
    Parameter("k1", 0.05, "impure quadratic damping coefficient k1 (x'*x term)", r"k_1"),
    Parameter("k2", 0.05, "impure cubic damping coefficient k2 (x'^2*x term)", r"k_2"),
    Parameter("gamma", 1.0, "linear stiffness gamma; gamma < 0 gives a double well", r"\gamma"),
    Parameter("alpha", 0.3, "parametric excitation amplitude alpha", r"\alpha"),
    Parameter("lambda", 1.0, "cubic (Duffing) stiffness lambda", r"\lambda"),
    Parameter("F", 1.0, "external forcing amplitude F", r"F"),
    Parameter("Omega", 1.0, "forcing angular frequency Omega; > 0", r"\Omega", positive=True),
)

INITIAL_CONDITIONS: tuple[Parameter, ...] = (
    Parameter("x0", 1.0, "initial displacement x(0)", r"x_0"),
    Parameter("v0", 1.0, "initial velocity x'(0)", r"v_0"),
)

#: Every scalar input of a trajectory, in the order the kernels store them (one row each).
FIELDS: tuple[Parameter, ...] = PARAMETERS + INITIAL_CONDITIONS
FIELD_NAMES: tuple[str, ...] = tuple(p.name for p in FIELDS)
DEFAULTS: dict[str, float] = {p.name: p.default for p in FIELDS}
_BY_NAME = {p.name: p for p in FIELDS}


def public_name(name: str) -> str:
    """``lam`` → ``lambda``; every other name is returned unchanged."""
    return "lambda" if name == "lam" else name


def python_name(name: str) -> str:
    """``lambda`` → ``lam`` (a Python keyword cannot be an identifier)."""
    return "lam" if name == "lambda" else name


def get_field(name: str) -> Parameter:
    """The :class:`Parameter` called ``name`` (public or Python spelling); ``ValueError`` if none."""
    try:
        return _BY_NAME[public_name(name)]
    except KeyError:
        raise InputError((name,), f"unknown parameter; known are {', '.join(FIELD_NAMES)}", code="unknown_name",
                         quote=True) from None


def resolve_fields(values: Mapping[str, object] | None = None) -> tuple[tuple[int, ...], np.ndarray]:
    """Validate ``values`` and broadcast them with the defaults into one field table.

    ``values`` maps public (or Python) names to scalars or array-likes; missing fields take
    their defaults. Returns ``(shape, table)``: ``shape`` is the broadcast shape of the
    given arrays and ``table`` a C-contiguous float64 array of shape
    ``(len(FIELDS), prod(shape))``, row ``i`` holding field ``FIELDS[i]`` for every point.

    Raises ``ValueError`` naming the field for an unknown name, a non-numeric, NaN or
    infinite value, a non-positive Omega, or shapes that do not broadcast.
    """
    values = dict(values or {})
    arrays: dict[str, np.ndarray] = {}
    for key, value in values.items():
        field = get_field(key)
        if field.name in arrays:
            raise InputError((field.name,), "given twice (as 'lambda' and 'lam')", code="conflict", quote=True)
        arrays[field.name] = check_array(field.option, value)
    try:
        shape = np.broadcast_shapes(*(a.shape for a in arrays.values())) if arrays else ()
    except ValueError:
        shapes = ", ".join(f"{k}{a.shape}" for k, a in arrays.items())
        raise InputError(("parameters",), f"shapes do not broadcast together: {shapes}", code="conflict") from None
    n = math.prod(shape)
    table = np.empty((len(FIELDS), n), dtype=np.float64)
    for i, field in enumerate(FIELDS):
        if field.name in arrays:
            table[i] = np.broadcast_to(arrays[field.name], shape).reshape(n)
        else:
            table[i] = field.default
    return shape, table


def forcing_period(Omega):
    """The forcing period T = 2*pi/Omega (dimensionless time), elementwise."""
    return 2.0 * np.pi / np.asarray(Omega, dtype=np.float64)
