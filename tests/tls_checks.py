"""A dask scheduler's TLS, checked from outside: who connects and who is refused.

:func:`assert_refuses_strangers` tries the ways in that lack the cluster's certificate, each
within a few seconds: plain ``tcp://``, ``tls://`` with no certificate at all, ``tls://`` with a
certificate of another CA, and a raw TLS connection that trusts the cluster's CA but presents no
client certificate (so the refusal is the scheduler's, in its handshake, not our client's).
:func:`tls_client` connects with the certificate (:mod:`rayduff.commands.certs`' pair).
"""

from __future__ import annotations

import gc
import socket
import ssl
import warnings

import dask.config
from distributed import Client
from distributed.security import Security

__all__ = ["TLS_CONFIG_OFF", "tls_security", "tls_client", "assert_refuses_strangers"]

#: dask configuration with no TLS at all: what a client without the certificates has
TLS_CONFIG_OFF = {"distributed.comm.require-encryption": False, "distributed.comm.tls.ca-file": None,
                  "distributed.comm.tls.client.cert": None, "distributed.comm.tls.client.key": None}
REFUSE_TIMEOUT = "8s"


def tls_security(cert: str, key: str) -> Security:
    """The client's security with the cluster's pair (PEM text), encryption required."""
    return Security(tls_ca_file=cert, tls_client_cert=cert, tls_client_key=key, require_encryption=True)


def tls_client(address: str, cert: str, key: str, timeout: str = "30s") -> Client:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the containers' Python may differ in its patch version
        return Client(address, security=tls_security(cert, key), timeout=timeout, set_as_default=False)


def _refused(address: str, security: Security) -> str:
    """Why a client with ``security`` did not connect to ``address`` (AssertionError if it did).

    The refused client is finalised here, before this returns (:func:`gc.collect`).
    DESIGN CHOICE: a ``Client`` whose constructor raised stays alive in a reference cycle (its
    exception's traceback) until the cyclic garbage collector runs its ``__del__``, which closes
    it and then takes distributed's ``LoopRunner._lock``, one non-reentrant lock for the
    whole process. ``LoopRunner.start`` allocates while holding that lock, so a collection
    that starts there (the next ``Client``, e.g. :func:`tls_client` right after the refusals)
    deadlocks the thread on itself. That happened in tests/test_objectstore_stack.py: it hung
    until pytest-timeout's alarm at 600 s, and the alarm's exception, raised inside
    ``__del__``, was swallowed, so the test passed, 10 minutes late (two CI runs)."""
    try:
        client = Client(address, security=security, timeout=REFUSE_TIMEOUT, set_as_default=False)
    except Exception as exc:  # noqa: BLE001  (each refusal has its own exception type in distributed)
        reason = f"{type(exc).__name__}: {exc}"
    else:
        client.close()
        raise AssertionError(f"a client connected to {address} with {security!r}")
    gc.collect()  # the refused client's cycle, outside the except block (which holds its traceback)
    return reason


def assert_refuses_strangers(host: str, port: int, cert: str) -> dict[str, str]:
    """Assert that the TLS scheduler at ``host:port`` admits no client without a certificate of
    its CA (``cert``: the cluster's certificate, PEM); return each attempt's refusal."""
    out = {}
    with dask.config.set(TLS_CONFIG_OFF):
        out["tcp"] = _refused(f"tcp://{host}:{port}", Security())
        out["tls, no certificate"] = _refused(f"tls://{host}:{port}", Security())
        other = Security.temporary()  # a pair of another CA
        out["tls, another CA"] = _refused(f"tls://{host}:{port}", other)
    # the cluster's CA trusted, no client certificate: the scheduler ends the handshake
    ctx = ssl.create_default_context(cadata=cert)
    ctx.check_hostname = False  # dask's certificates name no host (distributed.Security does the same)
    try:
        with socket.create_connection((host, port), timeout=8) as raw, ctx.wrap_socket(raw) as tls:
            tls.sendall(b"\0" * 8)
            data = tls.recv(64)
        assert data == b"", f"the scheduler answered a client without a certificate: {data!r}"
        out["raw tls, CA only"] = "closed"
    except (ssl.SSLError, ConnectionError) as exc:
        out["raw tls, CA only"] = f"{type(exc).__name__}: {exc}"
    return out
