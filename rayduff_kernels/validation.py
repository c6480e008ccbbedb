"""The one validator of every input: option specifications and the structured error all layers raise.

Every bound and type of an input is stated once, as an :class:`Option` (an option of the
kernels, of a scan kind, or a keyword of a kernel function) or as a model
:class:`~rayduff_kernels.model.Parameter`, and checked by :meth:`Option.check` (scalars) or
:func:`check_array` (arrays). The same objects give the JSON schema the HTTP layer documents
(:meth:`Option.json_schema`), so the schema and the checks cannot drift apart.

A failed check raises :class:`InputError`, a ``ValueError`` that keeps the *location* of the
offending input as a tuple (``("options", "samples")``, ``("axes", "F", "values", 1)``) and
what is wrong as a *code* from the closed set :data:`ErrorCode`, which the HTTP layer passes on
so that clients branch on it, not on the wording. A caller that nests the input under its own
name prefixes the location (:meth:`InputError.within`); nothing ever parses a location back
out of a message.

DESIGN CHOICE: the error renders as ``"<location>: <message>"``, with a location of one name
quoted (``'F': must be finite ...``) where the caller is the kernels' Python API, whose inputs
are keyword-like names, and dotted (``options.samples: ...``, ``axes.F.values[1]: ...``) where
it is a request document. Both spellings predate this module; tests and users match them.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, replace
from typing import Any, ClassVar, Iterable, Literal, Mapping, Sequence, get_args

import numpy as np

__all__ = ["ERROR_CODES", "ErrorCode", "InputError", "Loc", "Option", "OptionType", "check_array", "check_code",
           "check_options", "render_loc"]

#: A location inside an input document: member names and list indices, outermost first.
Loc = tuple["str | int", ...]

OptionType = Literal["integer", "number", "string", "boolean"]

#: What is wrong with an input, for a program to branch on (the message is for people):
#: ``invalid_value``: not of the type, form or shape the input takes (the default);
#: ``out_of_range``: a number or a count outside its bounds (bounds set by another input included);
#: ``unknown_name``: a name (member, option, parameter, kind, input) that is not known;
#: ``not_allowed``: a known name or value this kind or place does not take;
#: ``missing``: a required member is absent;
#: ``conflict``: inputs that contradict each other (given twice, in two forms, not matching);
#: ``too_large``: more than this service's limits (HTTP 413);
#: ``not_found``: a job the input names does not exist;
#: ``not_ready``: a job the input names has not (yet) succeeded.
ErrorCode = Literal["invalid_value", "out_of_range", "unknown_name", "not_allowed", "missing", "conflict",
                    "too_large", "not_found", "not_ready"]
ERROR_CODES: frozenset[str] = frozenset(get_args(ErrorCode))


def check_code(code: Any) -> ErrorCode:
    """``code`` if it is one of :data:`ERROR_CODES`; ``TypeError`` otherwise (a programming
    error, as a call outside the ``Literal`` is to a type checker)."""
    if code not in ERROR_CODES:
        raise TypeError(f"error code {code!r} is not one of {', '.join(sorted(ERROR_CODES))}")
    return code


def render_loc(loc: Loc, *, quote: bool = False) -> str:
    """``("axes", "F", "values", 1)`` → ``"axes.F.values[1]"``; with ``quote`` a single name is
    quoted (``("F",)`` → ``"'F'"``)."""
    if quote and len(loc) == 1 and isinstance(loc[0], str):
        return repr(loc[0])
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            out += ("." if out else "") + str(part)
    return out


class InputError(ValueError):
    """An input that does not fit: where it is (``loc``), why (``message``) and what kind of
    misfit (``code``, one of :data:`ErrorCode`).

    ``code`` defaults to ``"missing"`` with ``missing``, else to the class's
    :attr:`default_code` (``invalid_value``; a subclass names its own): most refusals are of a
    value's type or form, and their raise sites need not say so.
    ``missing``: the last element of ``loc`` names a member that is absent; the error then
    concerns the object that lacks it (:attr:`field_loc`), which is what an HTTP problem
    names as its ``field`` (a missing member is not a part of the request).
    ``quote``: render a one-name location quoted (the kernels' Python API)."""

    default_code: ClassVar[ErrorCode] = "invalid_value"

    def __init__(self, loc: Sequence[str | int], message: str, *, code: ErrorCode | None = None,
                 missing: bool = False, quote: bool = False):
        self.loc: Loc = tuple(loc)
        self.message = message
        if code is None:
            code = "missing" if missing else self.default_code
        self.code: ErrorCode = check_code(code)
        self.missing = missing
        self.quote = quote
        super().__init__(str(self))

    def __str__(self) -> str:
        where = render_loc(self.loc, quote=self.quote)
        return f"{where}: {self.message}" if where else self.message

    @property
    def field_loc(self) -> Loc:
        """The part of the input the error is about: ``loc``, or for a missing member the object."""
        return self.loc[:-1] if self.missing else self.loc

    def within(self, *prefix: str | int) -> "InputError":
        """The same error located inside ``prefix`` (rendered dotted)."""
        return InputError(tuple(prefix) + self.loc, self.message, code=self.code, missing=self.missing)

    def __reduce__(self):  # picklable across processes (dask)
        return (_rebuild, (self.loc, self.message, self.code, self.missing, self.quote))


def _rebuild(loc, message, code, missing, quote):
    return InputError(loc, message, code=code, missing=missing, quote=quote)


def _is_int(value: Any) -> bool:
    return isinstance(value, numbers.Integral) and not isinstance(value, (bool, np.bool_))


def _is_real(value: Any) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))


@dataclass(frozen=True)
class Option:
    """One named input with a default: its type, bounds, choices and documentation.

    ``type`` is the JSON type (``integer``, ``number``, ``string``, ``boolean``); ``minimum``
    (exclusive when ``exclusive_minimum``) and ``maximum`` bound numbers; ``choices`` lists
    the strings allowed. ``default`` None means a default that depends on the request, which
    ``description`` then explains. Units are stated in ``description``.
    """

    name: str
    type: OptionType
    default: Any
    description: str
    minimum: float | None = None
    maximum: float | None = None
    exclusive_minimum: bool = False
    choices: tuple[str, ...] | None = None

    def renamed(self, name: str, **changes: Any) -> "Option":
        """This option under another name (and other fields changed): a kind offering a kernel's
        keyword under a name of its own keeps the kernel's bounds and default."""
        return replace(self, name=name, **changes)

    # ------------------------------------------------------------------ checking
    def check(self, value: Any, loc: Sequence[str | int] | None = None, *, quote: bool | None = None) -> Any:
        """``value`` normalised (``int``, ``float``, ``str`` or ``bool``), or :class:`InputError`
        at ``loc`` (default: the option's own name, quoted)."""
        if loc is None:
            loc, quote = (self.name,), True if quote is None else quote
        loc = tuple(loc)

        def fail(message: str, code: ErrorCode = "invalid_value"):
            raise InputError(loc, message, code=code, quote=bool(quote))

        if self.type == "boolean":
            if not isinstance(value, (bool, np.bool_)):
                fail(f"must be true or false, got {value!r}")
            return bool(value)
        if self.type == "string":
            if not isinstance(value, str):
                fail(f"must be a string, got {value!r}")
            if self.choices and value not in self.choices:
                fail(f"must be one of {', '.join(self.choices)}, got {value!r}")
            return value
        if self.type == "integer":
            if not _is_int(value):
                fail(f"must be an integer, got {value!r}")
            value = int(value)
        else:
            if not _is_real(value):
                fail(f"must be a number, got {value!r}")
            value = float(value)
            if not math.isfinite(value):
                fail("must be finite (got NaN or infinity)")
        bound = self._bound_message(value)
        if bound:
            fail(f"{bound}, got {value!r}", "out_of_range")
        return value

    def _bound_message(self, value: float) -> str | None:
        lo, hi = self.minimum, self.maximum
        if lo is not None and (value < lo or (self.exclusive_minimum and value == lo)):
            return f"must be {'>' if self.exclusive_minimum else '>='} {lo}"
        if hi is not None and value > hi:
            return f"must be <= {hi}"
        return None

    # ------------------------------------------------------------------ documentation
    def describe(self) -> dict[str, Any]:
        """Type, default, description and bounds, for documentation (absent items left out)."""
        out: dict[str, Any] = {"type": self.type, "description": self.description}
        if self.default is not None:
            out["default"] = self.default
        if self.minimum is not None:
            out["minimum"] = self.minimum
            if self.exclusive_minimum:
                out["exclusive_minimum"] = True
        if self.maximum is not None:
            out["maximum"] = self.maximum
        if self.choices:
            out["choices"] = list(self.choices)
        return out

    def json_schema(self) -> dict[str, Any]:
        """The JSON schema of the values :meth:`check` accepts."""
        schema: dict[str, Any] = {"type": self.type, "description": self.description}
        if self.default is not None:
            schema["default"] = self.default
        if self.choices:
            schema["enum"] = list(self.choices)
        if self.minimum is not None:
            schema["exclusiveMinimum" if self.exclusive_minimum else "minimum"] = self.minimum
        if self.maximum is not None:
            schema["maximum"] = self.maximum
        return schema


def check_array(option: Option, value: Any, loc: Sequence[str | int] | None = None, *,
                quote: bool | None = None) -> np.ndarray:
    """``value`` (a number or array-like) as a float64 array, every element checked against
    ``option``'s bounds (a ``number`` option); :class:`InputError` at ``loc`` otherwise."""
    if loc is None:
        loc, quote = (option.name,), True if quote is None else quote
    loc = tuple(loc)
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise InputError(loc, "must be a number or an array of numbers", quote=bool(quote)) from None
    if not np.all(np.isfinite(arr)):
        raise InputError(loc, "must be finite (got NaN or infinity)", quote=bool(quote))
    bad = _violations(option, arr)
    if bad is not None:
        raise InputError(loc, bad, code="out_of_range", quote=bool(quote))
    return arr


def _violations(option: Option, arr: np.ndarray) -> str | None:
    lo, hi = option.minimum, option.maximum
    if lo is not None and np.any((arr < lo) | ((arr == lo) if option.exclusive_minimum else False)):
        return f"must be {'>' if option.exclusive_minimum else '>='} {lo:g}"
    if hi is not None and np.any(arr > hi):
        return f"must be <= {hi:g}"
    return None


def check_options(options: Iterable[Option], values: Mapping[str, Any]) -> dict[str, Any]:
    """Check keyword arguments ``values`` (name → value; a missing one takes its default) against
    ``options``; returns them normalised. For the kernels' functions: errors name the keyword."""
    out = {}
    for opt in options:
        out[opt.name] = opt.check(values[opt.name]) if opt.name in values else opt.default
    return out
