"""``rayduff certs DIR``: the TLS certificate and key of a dask cluster (scheduler, workers and
the service's client), for docker-compose.objectstore.yml or any cluster run with dask's TLS.

It writes ``DIR/tls-cert.pem`` (the certificate, which is also the cluster's CA) and
``DIR/tls-key.pem`` (its private key, readable by the owner only), and refuses to overwrite
either. Every role gets both through dask's configuration: ``distributed.comm.tls.ca-file``
and ``distributed.comm.tls.<role>.cert`` / ``.key`` (``DASK_DISTRIBUTED__COMM__TLS__CA_FILE``
and so on), as a path or as the PEM text itself, which distributed accepts in place of a path
(:class:`distributed.Security`): so a container gets them in its environment, without a shared
volume.

DESIGN CHOICE: distributed's own :meth:`distributed.Security.temporary` makes them (a
self-signed RSA-2048 certificate, valid 365 days, one for every role) rather than x509 code of
ours: dask checks no host names and no roles (any certificate its CA signed is admitted, as
scheduler, worker or client alike), so a chain of CA and one certificate per role would add
files and no protection. The mutual check is what keeps others out: a peer without a
certificate of this CA is refused in the TLS handshake. Run the command again (into a new
folder) before the year is out, and restart the cluster with the new pair.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

HELP = "write the TLS certificate and key of a dask cluster (scheduler, workers, the service's client)"
CERT_FILE, KEY_FILE = "tls-cert.pem", "tls-key.pem"


def register(subparsers) -> None:
    p = subparsers.add_parser("certs", help=HELP, description=HELP)
    p.add_argument("directory", metavar="DIR", help=f"the folder to write {CERT_FILE} and {KEY_FILE} into "
                   "(made if missing; existing files are not overwritten)")
    p.set_defaults(func=run)


def run(args) -> int:
    # deferred: every command's module is imported to build the parser, and the client
    # commands must not load dask (tests/test_architecture.py)
    from distributed.security import Security

    folder = Path(args.directory)
    cert_path, key_path = folder / CERT_FILE, folder / KEY_FILE
    existing = [str(p) for p in (cert_path, key_path) if p.exists()]
    if existing:
        print(f"rayduff certs: error: DIR: {' and '.join(existing)} already exist (not overwritten); "
              "give a new folder", file=sys.stderr)
        return 2
    if folder.exists() and not folder.is_dir():
        print(f"rayduff certs: error: DIR: {folder} is not a folder", file=sys.stderr)
        return 2
    pair = Security.temporary()  # every role's cert and key are the same pair
    try:
        folder.mkdir(parents=True, exist_ok=True)
        _write(cert_path, pair.tls_ca_file, 0o644)
        _write(key_path, pair.tls_client_key, 0o600)
    except OSError as exc:
        print(f"rayduff certs: error: DIR: cannot write into {folder}: {exc.strerror or exc}", file=sys.stderr)
        return 2
    print(f"rayduff certs: wrote {cert_path} and {key_path} (keep the key to yourself; valid 365 days)",
          file=sys.stderr)
    return 0


def _write(path: Path, text: str, mode: int) -> None:
    """``text`` into a new file made with ``mode`` (never readable by others in between)."""
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, mode)
    with os.fdopen(fd, "w") as f:
        f.write(text)
