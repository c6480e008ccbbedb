"""The job list's ``datetime`` and ``minDuration``/``maxDuration`` parameters, parsed into ledger bounds.

OGC API - Processes 1.0, /req/job-list/datetime-definition: ``datetime`` is an RFC 3339
date-time or an interval ``start/end`` whose open end is ``..`` or empty; a job matches when its
``created`` time intersects it (/req/job-list/datetime-response). Durations are whole seconds
(/req/job-list/duration-definition). Bad values are 422 problems naming the parameter.
"""

from __future__ import annotations

import calendar
import datetime as _dt
import math
import re
from fractions import Fraction

from service.problems import invalid_input

__all__ = ["created_bounds", "duration_bound", "ledger_time"]

# RFC 3339, 5.6 (date-time); "T" and "Z" in either case, a space for "T" as its 5.6 note allows
_DATE_TIME = re.compile(
    r"^(\d{4})-(\d{2})-(\d{2})[Tt ](\d{2}):(\d{2}):(\d{2})(?:\.(\d+))?(?:([Zz])|([+-])(\d{2}):(\d{2}))$")


def _instant(text: str, field: str) -> Fraction:
    """Seconds since 1970-01-01T00:00:00Z of an RFC 3339 date-time, exactly (fractions kept)."""
    m = _DATE_TIME.match(text)
    if not m:
        raise invalid_input([(field, f"{text!r} is not an RFC 3339 date-time such as 2024-05-01T12:00:00Z "
                                     "(with a time zone: Z or +hh:mm)")])
    year, month, day, hour, minute, second = (int(g) for g in m.groups()[:6])
    try:
        _dt.datetime(year, month, day, hour, minute, min(second, 59))  # (a leap second, 60, is allowed)
    except ValueError as exc:
        raise invalid_input([(field, f"{text!r} is not a valid date-time: {exc}")]) from None
    if second > 60 or (m.group(9) and (int(m.group(10)) > 23 or int(m.group(11)) > 59)):
        raise invalid_input([(field, f"{text!r} is not a valid date-time")])
    seconds = Fraction(calendar.timegm((year, month, day, hour, minute, second, 0, 0, 0)))
    if m.group(7):
        seconds += Fraction(int(m.group(7)), 10 ** len(m.group(7)))
    if m.group(9):
        offset = 3600 * int(m.group(10)) + 60 * int(m.group(11))
        seconds -= offset if m.group(9) == "+" else -offset
    return seconds


def ledger_time(ms: int) -> str:
    """Milliseconds since the epoch as the ledger writes times (``2024-05-01T12:00:00.000Z``)."""
    t = _dt.datetime(1970, 1, 1, tzinfo=_dt.timezone.utc) + _dt.timedelta(milliseconds=ms)
    return t.isoformat(timespec="milliseconds").replace("+00:00", "Z")


def created_bounds(value: str | None) -> tuple[str | None, str | None]:
    """``datetime`` → the (first, last) ``created`` times that match, both included, as ledger
    time strings; None for an open end. The ledger records milliseconds, so a start is rounded
    up and an end down to one (an instant between two milliseconds matches no job)."""
    if value is None:
        return None, None
    field = "datetime"
    parts = value.split("/")
    if len(parts) > 2:
        raise invalid_input([(field, f"{value!r}: give a date-time or one interval start/end")])
    if len(parts) == 1:
        start = end = _instant(value, field)
    else:
        open_ = ("", "..")
        start = None if parts[0] in open_ else _instant(parts[0], field)
        end = None if parts[1] in open_ else _instant(parts[1], field)
        if start is None and end is None:
            raise invalid_input([(field, f"{value!r}: an interval needs a date-time at one end at least")])
        if start is not None and end is not None and start > end:
            raise invalid_input([(field, f"{value!r}: the interval ends before it starts")])
    lo = None if start is None else ledger_time(math.ceil(start * 1000))
    hi = None if end is None else ledger_time(math.floor(end * 1000))
    return lo, hi


def duration_bound(values: list[int] | None, field: str) -> int | None:
    """``minDuration``/``maxDuration`` (seconds) → the bound, or None when not given."""
    if not values:
        return None
    if len(values) > 1:
        raise invalid_input([(field, f"give one number of seconds, got {len(values)}: {values}")])
    if values[0] < 0:
        raise invalid_input([(field, f"a duration is >= 0 seconds, got {values[0]}")])
    return int(values[0])
