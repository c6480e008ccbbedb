"""What a ``tls://`` scheduler address needs of dask's configuration in the service's process.

DESIGN CHOICE: one source of truth for the cluster's TLS: dask's own configuration
(``distributed.comm.tls.*``, from ``DASK_DISTRIBUTED__COMM__TLS__*`` variables or dask's YAML
files), which ``dask scheduler``, ``dask worker`` and the service's ``distributed.Client`` all
read; the service has no TLS settings of its own. Its settings only refuse a ``tls://``
address where that configuration lacks the client's certificate, with one line naming what
is missing, instead of distributed's ``TLS expects a `ssl_context` argument`` at start-up.
Each value is a path or the PEM text itself (distributed takes either; ``rayduff certs`` makes
them).
"""

from __future__ import annotations

import dask.config

__all__ = ["CLIENT_TLS_KEYS", "missing_client_tls"]

#: dask configuration key → its environment variable: what a client needs to speak TLS (the
#: key may instead be appended to the certificate, distributed's ``tls_client_key``).
CLIENT_TLS_KEYS = {
    "distributed.comm.tls.ca-file": "DASK_DISTRIBUTED__COMM__TLS__CA_FILE",
    "distributed.comm.tls.client.cert": "DASK_DISTRIBUTED__COMM__TLS__CLIENT__CERT",
}


def missing_client_tls(address: str) -> list[str]:
    """The environment variables of :data:`CLIENT_TLS_KEYS` not set in dask's configuration
    when ``address`` is a ``tls://`` one (``[]`` for any other address)."""
    if not address.strip().lower().startswith("tls://"):
        return []
    return [env for key, env in CLIENT_TLS_KEYS.items() if not dask.config.get(key, None)]
