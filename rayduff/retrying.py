"""The client's retry policy: which failed requests are tried again, and after how long (on httpx-retries).

Retried, with backoff, up to ``retries`` times and ``retry_wait`` seconds of waiting in all:

* **429 and 503**, for every method: both say the request was not carried out (a job refused
  with 429 was never created); the wait is the answer's ``Retry-After`` (delay-seconds or an
  HTTP-date);
* **502 and 504** (a reverse proxy whose upstream is down or slow) and a connection that broke
  or timed out while reading, for the methods that may be repeated (GET, HEAD, DELETE, OPTIONS):
  a POST may have reached the service, and repeated it would create a second job;
* a connection that could not be made (refused, reset while connecting, timed out connecting),
  for every method: nothing reached the service. This is what lets ``Job.wait()`` ride out an
  API restart.

Where no ``Retry-After`` is given the waits are 1, 2, 4 ... 30 s (:func:`retry_after`), each
cut by a random share of up to half (jitter: the clients of a restarted server do not all come
back at once).

DESIGN CHOICE: the retrying is httpx-retries' :class:`~httpx_retries.RetryTransport` (a
maintained retry transport for httpx), not a loop of ours around each request: it retries below
the client, for every request alike, and its ``Retry`` is configured per request (through the
request's ``retry`` extension) by method. The sum of the waits is capped by ``retry_wait``
(its ``total_timeout``): a ``Retry-After`` longer than what is left of it is cut to what is left,
and one last try is made then.
"""

from __future__ import annotations

import email.utils
import random
import time

import httpx
from httpx_retries import Retry, RetryTransport

__all__ = ["ClientRetry", "retry_for", "retrying_transport", "retry_after", "RETRY_STATUSES", "BACKOFF_CAP"]

#: Answers that say "not now" (the request was not carried out): retried for every method.
RETRY_STATUSES = (429, 503)
#: Answers of a reverse proxy whose upstream is away: retried for the methods that may be repeated.
GATEWAY_STATUSES = (502, 504)
#: The methods a retry may repeat whatever happened to the first try (RFC 9110 9.2.2, idempotent).
REPEATABLE = ("GET", "HEAD", "DELETE", "OPTIONS")
#: The longest wait between two tries where the server named none (seconds).
BACKOFF_CAP = 30.0

#: Nothing reached the server: safe to try again for any method.
_NOT_CONNECTED = (httpx.ConnectError, httpx.ConnectTimeout)
#: The connection broke or timed out after the request may have been sent.
_BROKEN = (httpx.TimeoutException, httpx.NetworkError, httpx.RemoteProtocolError)


def retry_after(value: str | None, attempt: int, now: float | None = None) -> float:
    """Seconds to wait before retry number ``attempt`` (0-based): the ``Retry-After`` header
    ``value`` (delay-seconds or an HTTP-date, RFC 9110 10.2.3), else 1, 2, 4 ... 30 s."""
    if value:
        text = value.strip()
        if text.isdigit():
            return float(text)
        try:
            when = email.utils.parsedate_to_datetime(text)
        except (TypeError, ValueError, IndexError):
            when = None
        if when is not None and when.tzinfo is not None:
            return max(0.0, when.timestamp() - (time.time() if now is None else now))
    return float(min(BACKOFF_CAP, 2 ** attempt))


class ClientRetry(Retry):
    """httpx-retries' ``Retry`` with this client's backoff where no ``Retry-After`` is given."""

    def backoff_strategy(self) -> float:
        # attempts_made is 1 before the first retry's wait: 1 s, then 2, 4 ... 30, each less up to half
        return retry_after(None, max(0, self.attempts_made - 1)) * random.uniform(0.5, 1.0)


def retry_for(method: str, *, retries: int, retry_wait: float) -> ClientRetry:
    """The retry policy of one request of ``method`` (see the module's list)."""
    repeatable = method.upper() in REPEATABLE
    return ClientRetry(
        total=retries if retry_wait > 0 else 0,
        allowed_methods=[method.upper()],
        status_forcelist=RETRY_STATUSES + (GATEWAY_STATUSES if repeatable else ()),
        retry_on_exceptions=_BROKEN if repeatable else _NOT_CONNECTED,
        respect_retry_after_header=True,
        # a Retry-After is honoured up to the whole budget (its cap per wait); total_timeout cuts the sum
        max_backoff_wait=max(retry_wait, BACKOFF_CAP),
        backoff_factor=1.0,  # nonzero: the library asks backoff_strategy (ours) where no Retry-After is given
        total_timeout=retry_wait if retry_wait > 0 else None,
    )


def retrying_transport(transport: httpx.BaseTransport | None = None) -> RetryTransport:
    """The transport of a client: ``transport`` (default: httpx's own) under httpx-retries'
    retry transport, which takes each request's policy from its ``retry`` extension."""
    return RetryTransport(transport=transport or httpx.HTTPTransport(), retry=Retry(total=0))
