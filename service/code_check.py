"""The service's code hash on its dask scheduler: published by the service, compared by ``rayduff worker``.

The hash is the result cache's (:func:`service.result_cache.code_hash`): the source files of the
computing code. A worker running other code would write other numbers under the same cache key,
so a worker that joins from another host compares its own hash with the service's before it
takes a task, and refuses where they differ (:func:`check`).

DESIGN CHOICE: the service's hash travels through the scheduler's metadata store
(``Client.set_metadata`` / ``get_metadata``), not an HTTP endpoint of the API: the scheduler
address is all a joining worker is given and all it must reach (on a cluster the API may be on
a host or port the workers cannot open, behind a token), and the value is there as soon as
the service has connected, before any task is submitted.
"""

from __future__ import annotations

from service.result_cache import code_hash

__all__ = ["METADATA_KEY", "CodeMismatch", "publish", "published", "check"]

#: The scheduler metadata key the service's code hash is stored under.
METADATA_KEY = "rayduff-code-hash"


class CodeMismatch(RuntimeError):
    """The worker's code is not the service's (or no service has published its code): one line."""


def publish(client) -> str:
    """Store this process's code hash on ``client``'s scheduler; return it."""
    value = code_hash()
    client.set_metadata(METADATA_KEY, value)
    return value


def published(client) -> str | None:
    """The code hash a service published on ``client``'s scheduler (None: no service did)."""
    return client.get_metadata(METADATA_KEY, default=None)


def check(client, address: str) -> str:
    """This process's code hash when it equals the one published on the scheduler at
    ``address``; :class:`CodeMismatch` (one line, both hashes) otherwise."""
    ours, theirs = code_hash(), published(client)
    if theirs is None:
        raise CodeMismatch(f"the scheduler at {address} has no rayduff code hash: no rayduff service is "
                           f"connected to it (start `rayduff serve --cluster {address}` first)")
    if theirs != ours:
        raise CodeMismatch(f"this worker's code hash {ours} differs from the service's {theirs}: "
                           "install the service's version of rayduff here; refusing to take tasks")
    return ours
