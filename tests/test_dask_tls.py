"""The cluster's TLS without containers (issue 23, must show 6, the parts that need no docker).

``rayduff certs DIR`` writes a certificate that is its own CA and a key only its owner reads,
and refuses to overwrite them. Its PEM text, given as dask's configuration variables (as
docker-compose.objectstore.yml gives it), is what dask's configuration holds, unchanged. A
``dask scheduler`` and a ``dask worker`` started with those variables alone (dask's CLI, as in
the containers) run a task for a client with the pair, and refuse every client without it. The
service's settings refuse a ``tls://`` scheduler where dask's configuration lacks the client's
certificate, naming the setting and the missing variables.
"""

from __future__ import annotations

import datetime
import gc
import os
import signal
import stat
import subprocess
import sys

import dask.config
import pytest
from cryptography import x509
from distributed import Client

from conftest import REPO, free_port, wait_http
from rayduff.cli import main
from service.config import Settings, SettingsError
from tls_checks import TLS_CONFIG_OFF, assert_refuses_strangers, tls_client

pytestmark = pytest.mark.timeout(120)


def tls_env(cert: str, key: str, *roles: str) -> dict[str, str]:
    """The variables docker-compose.objectstore.yml gives a container of these roles."""
    env = {"DASK_DISTRIBUTED__COMM__REQUIRE_ENCRYPTION": "True", "DASK_DISTRIBUTED__COMM__TLS__CA_FILE": cert}
    for role in roles:
        env[f"DASK_DISTRIBUTED__COMM__TLS__{role.upper()}__CERT"] = cert
        env[f"DASK_DISTRIBUTED__COMM__TLS__{role.upper()}__KEY"] = key
    return env


@pytest.fixture(scope="module")
def pair(tmp_path_factory):
    folder = tmp_path_factory.mktemp("certs") / "new"  # made by the command
    assert main(["certs", str(folder)]) == 0
    return (folder / "tls-cert.pem").read_text(), (folder / "tls-key.pem").read_text(), folder


def test_certs_writes_a_self_signed_pair_the_owner_alone_reads(pair, capsys):
    cert_pem, key_pem, folder = pair
    cert = x509.load_pem_x509_certificate(cert_pem.encode())
    assert cert.issuer == cert.subject  # its own CA: what every role trusts
    now = datetime.datetime.now(datetime.timezone.utc)
    assert cert.not_valid_before_utc <= now < cert.not_valid_after_utc
    assert 364 <= (cert.not_valid_after_utc - now).days <= 365
    assert key_pem.startswith("-----BEGIN PRIVATE KEY-----")
    assert stat.S_IMODE(os.stat(folder / "tls-key.pem").st_mode) == 0o600
    assert not stat.S_IMODE(os.stat(folder / "tls-cert.pem").st_mode) & 0o022  # nobody else writes it

    # run again on the same folder: refused, nothing overwritten, the error names DIR and the files
    capsys.readouterr()
    assert main(["certs", str(folder)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("rayduff certs: error: DIR: ") and "tls-cert.pem" in err and "tls-key.pem" in err
    assert (folder / "tls-cert.pem").read_text() == cert_pem


def test_certs_refuses_a_file_as_its_folder_and_a_folder_it_cannot_make(tmp_path, capsys):
    target = tmp_path / "a-file"
    target.write_text("x")
    assert main(["certs", str(target)]) == 2
    assert f"DIR: {target} is not a folder" in capsys.readouterr().err
    assert main(["certs", str(target / "below")]) == 2  # a file where its parent folder would be
    assert capsys.readouterr().err.strip() == \
        f"rayduff certs: error: DIR: cannot write into {target / 'below'}: Not a directory"


def test_the_pem_text_passes_through_dask_variables_unchanged(pair):
    cert, key, _ = pair
    config = dask.config.collect_env(tls_env(cert, key, "worker"))

    def get(key: str):  # as distributed.Security reads it (dask takes "_" and "-" alike)
        return dask.config.get(key, config=config)

    assert get("distributed.comm.tls.ca-file") == cert
    assert get("distributed.comm.tls.worker.cert") == cert and get("distributed.comm.tls.worker.key") == key
    assert get("distributed.comm.require-encryption") is True


@pytest.mark.live
def test_dask_cli_with_the_variables_admits_the_pair_and_refuses_strangers(pair, tmp_path):
    cert, key, _ = pair
    port, http = free_port(), free_port()
    clean = {k: v for k, v in os.environ.items() if not k.startswith("DASK_")}
    procs = []
    try:
        for role, cmd in (("scheduler", ["scheduler", "--host", "tls://127.0.0.1", "--port", str(port),
                                         "--dashboard-address", f"127.0.0.1:{http}"]),
                          ("worker", ["worker", f"tls://127.0.0.1:{port}", "--nthreads", "1",
                                      "--host", "127.0.0.1", "--dashboard-address", "127.0.0.1:0"])):
            log = open(tmp_path / f"{role}.log", "wb")
            procs.append(subprocess.Popen([sys.executable, "-m", "dask", *cmd], cwd=REPO,
                                          env={**clean, **tls_env(cert, key, role)}, stdout=log,
                                          stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL))
            log.close()
            if role == "scheduler":
                wait_http(f"http://127.0.0.1:{http}/health", timeout=60, proc=procs[0])

        with dask.config.set(TLS_CONFIG_OFF), tls_client(f"tls://127.0.0.1:{port}", cert, key) as client:
            client.wait_for_workers(1, timeout=60)
            (worker,) = client.scheduler_info()["workers"]
            assert worker.startswith("tls://127.0.0.1:")
            assert client.submit(pow, 3, 4).result(timeout=30) == 81
        # with the garbage collector off only the helper's own collection can finalise a refused
        # client: none may be left for a later, automatic one (tls_checks._refused says why)
        gc.disable()
        try:
            before = {id(o) for o in gc.get_objects() if isinstance(o, Client)}
            refusals = assert_refuses_strangers("127.0.0.1", port, cert)
            left = [o.status for o in gc.get_objects() if isinstance(o, Client) and id(o) not in before]
        finally:
            gc.enable()
        print(refusals)
        assert set(refusals) == {"tcp", "tls, no certificate", "tls, another CA", "raw tls, CA only"}
        assert left == [], f"refused clients left for the garbage collector, by status: {left}"
    finally:
        for p in reversed(procs):
            p.send_signal(signal.SIGTERM)
        for p in reversed(procs):
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait(timeout=10)


@pytest.mark.parametrize("name", ["scheduler", "cluster"])
def test_a_tls_scheduler_without_the_client_certificate_is_refused_naming_the_setting(name):
    with dask.config.set(TLS_CONFIG_OFF):
        with pytest.raises(SettingsError) as err:
            Settings.from_env({f"RAYDUFF_{name.upper()}": "tls://127.0.0.1:8786"})
        assert [p[0] for p in err.value.problems] == [name]
        assert "DASK_DISTRIBUTED__COMM__TLS__CA_FILE, DASK_DISTRIBUTED__COMM__TLS__CLIENT__CERT" in str(err.value)
        assert Settings.from_env({f"RAYDUFF_{name.upper()}": "tcp://127.0.0.1:8786"}).cluster_address \
            == "tcp://127.0.0.1:8786"
    with dask.config.set({"distributed.comm.tls.ca-file": "/etc/ca.pem", "distributed.comm.tls.client.cert": "x"}):
        assert Settings.from_env({f"RAYDUFF_{name.upper()}": "tls://127.0.0.1:8786"}).cluster_address \
            == "tls://127.0.0.1:8786"
    with dask.config.set({**TLS_CONFIG_OFF, "distributed.comm.tls.ca-file": "/etc/ca.pem"}):
        with pytest.raises(SettingsError, match=r"not set: DASK_DISTRIBUTED__COMM__TLS__CLIENT__CERT$"):
            Settings.from_env({f"RAYDUFF_{name.upper()}": "tls://127.0.0.1:8786"})
