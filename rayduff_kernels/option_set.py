"""The base of the kernels' option dataclasses: fields that carry their :class:`Option`, checked alike.

:class:`ScanOptions` (scans) and :class:`~rayduff_kernels.continuation.ContinuationOptions`
(continuation runs) are frozen dataclasses of this base: each field is declared with
:func:`option_field` (or :func:`option_field_from`, to take another option's specification),
and the base checks every value with its :class:`~rayduff_kernels.validation.Option` when an
instance is made, builds instances from mappings (unknown names refused), and describes every
option for schemas and documentation. A subclass adds only its checks across fields
(:meth:`OptionSet.check_together`).
"""

from __future__ import annotations

from dataclasses import asdict, field, fields, replace
from typing import Any, Mapping

from .validation import InputError, Option

__all__ = ["OptionSet", "option_field", "option_field_from"]

_JSON_TYPES = {int: "integer", float: "number", str: "string", bool: "boolean"}


def option_field(default, description: str, *, minimum=None, maximum=None, exclusive_minimum=False, choices=None):
    """A dataclass field whose :class:`Option` (type from ``default``, bounds, choices) it carries."""
    # the option's name is filled in by OptionSet.options (a dataclass field does not know it yet)
    spec = Option("", _JSON_TYPES[type(default)], default, description, minimum=minimum, maximum=maximum,
                  exclusive_minimum=exclusive_minimum, choices=tuple(choices) if choices else None)
    return option_field_from(spec)


def option_field_from(spec: Option):
    """A dataclass field carrying ``spec`` (its default, bounds and description)."""
    return field(default=spec.default, metadata={"option": spec})


class OptionSet:
    """Checks, construction from mappings and descriptions shared by the option dataclasses."""

    def __post_init__(self):
        for f in fields(self):
            object.__setattr__(self, f.name, self.option(f.name).check(getattr(self, f.name)))
        self.check_together()

    def check_together(self) -> None:
        """Hook: checks across fields (an :class:`InputError` naming the field)."""

    @classmethod
    def options(cls) -> dict[str, Option]:
        """Option name → its specification, in field order."""
        cached = cls.__dict__.get("_options_cache")
        if cached is None:
            cached = {f.name: f.metadata["option"].renamed(f.name) for f in fields(cls)}
            cls._options_cache = cached
        return cached

    @classmethod
    def option(cls, name: str) -> Option:
        """The specification of option ``name`` (``KeyError`` if there is none)."""
        return cls.options()[name]

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any] | None):
        """Build from a mapping; unknown names raise :class:`InputError` naming them."""
        values = dict(values or {})
        known = cls.options()
        unknown = sorted(set(values) - set(known))
        if unknown:
            raise InputError((unknown[0],), f"unknown option; known are {', '.join(sorted(known))}", code="unknown_name",
                             quote=True)
        return cls(**values)

    @classmethod
    def coerce(cls, options):
        """An instance from an instance, a mapping of option names, or ``None`` (the defaults)."""
        if options is None:
            return cls()
        if isinstance(options, cls):
            return options
        if isinstance(options, Mapping):
            return cls.from_mapping(options)
        raise InputError(("options",), f"must be a {cls.__name__} or a mapping, got {type(options).__name__}",
                         quote=True)

    def replace(self, **changes):
        return replace(self, **changes)

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def describe(cls) -> dict[str, dict[str, Any]]:
        """Every option: type name, default, description and bounds (for schemas and docs)."""
        return {name: opt.describe() for name, opt in cls.options().items()}
