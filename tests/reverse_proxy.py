"""A real reverse proxy for the tests: Debian's nginx on loopback in front of ``rayduff serve``,
under the path prefix :data:`PREFIX` (the service started with ``--root-path /rayduff``).

Two nginx servers in front of the one API, each passing ``/rayduff/x`` on as ``/x`` (the usual
``proxy_pass http://api/;``): ``plain`` says the client came over http, ``tls`` over https (as a
proxy that terminates TLS does). Its access log (:meth:`Nginx.requests`) is every request that
reached it, prefix or not: a request of a page that escaped the prefix is in it too.

The fixture :func:`proxied` (import it into a test module) starts the pair; nginx is skipped
where it is not installed (``apt-get install -y nginx``).
"""

from __future__ import annotations

import shutil
import signal
import socket
import subprocess
import time
from pathlib import Path

import pytest

from conftest import free_port

__all__ = ["PREFIX", "Nginx", "proxied", "require_nginx"]

PREFIX = "/rayduff"

#: One server of the proxy: the prefix stripped, the Host kept, the scheme the client used said.
SERVER = """
    server {{
        listen 127.0.0.1:{port};
        location {prefix}/ {{
            proxy_pass http://127.0.0.1:{api}/;
            proxy_set_header Host $http_host;
            proxy_set_header X-Forwarded-For $remote_addr;
            proxy_set_header X-Forwarded-Proto {scheme};
        }}
    }}"""
NGINX_CONF = """
daemon off;
master_process off;
worker_processes 1;
error_log {d}/error.log info;
pid {d}/nginx.pid;
events {{ worker_connections 64; }}
http {{
    log_format requests '$server_port $request_method $request_uri $status';
    access_log {d}/access.log requests;
    client_body_temp_path {d}/body;
    proxy_temp_path {d}/proxy;
    fastcgi_temp_path {d}/fastcgi;
    uwsgi_temp_path {d}/uwsgi;
    scgi_temp_path {d}/scgi;
    proxy_http_version 1.1;
    proxy_buffering off;
{servers}
}}
"""


def require_nginx() -> None:
    if shutil.which("nginx") is None:
        pytest.skip("nginx is not installed (apt-get install -y nginx)")


class Nginx:
    """nginx in the foreground on loopback, its files in ``folder``."""

    def __init__(self, folder: Path, api_port: int):
        self.folder = folder
        self.plain, self.tls = free_port(), free_port()
        folder.mkdir(parents=True, exist_ok=True)
        conf = folder / "nginx.conf"
        servers = "".join(SERVER.format(port=port, prefix=PREFIX, api=api_port, scheme=scheme)
                          for port, scheme in ((self.plain, "$scheme"), (self.tls, "https")))
        conf.write_text(NGINX_CONF.format(d=folder, servers=servers))
        self.proc = subprocess.Popen(["nginx", "-p", str(folder), "-c", str(conf)], stdout=subprocess.DEVNULL,
                                     stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, start_new_session=True)
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline:
            try:  # listening on both: connected to, no request made (the access log is the tests' own)
                for port in (self.plain, self.tls):
                    socket.create_connection(("127.0.0.1", port), timeout=2).close()
                return
            except OSError:
                if self.proc.poll() is not None:
                    break
                time.sleep(0.1)
        self.close()
        raise RuntimeError("nginx did not start: " + (folder / "error.log").read_text(errors="replace")[-2000:])

    def requests(self) -> list[tuple[int, str, str, int]]:
        """Every request nginx answered so far: (its server's port, method, URI as sent, status).
        (nginx writes each line as the request ends, unbuffered, so a finished one is there.)"""
        rows = []
        for line in (self.folder / "access.log").read_text(errors="replace").splitlines():
            port, method, uri, status = line.split(" ")
            rows.append((int(port), method, uri, int(status)))
        return rows

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=10)


@pytest.fixture
def proxied(server_factory, tmp_path):
    """``start(**server settings) -> (server, nginx)``: a server under ``--root-path`` :data:`PREFIX`
    (answering to 127.0.0.1 and localhost only, ``--trusted-hosts``) behind a new :class:`Nginx`."""
    require_nginx()
    started: list[Nginx] = []

    def start(args=(), **settings):
        server = server_factory(tmp_path / "data", args=["--root-path", PREFIX, "--trusted-hosts", "127.0.0.1,localhost",
                                                         *args], **settings)
        started.append(Nginx(tmp_path / "nginx", server.port))
        return server, started[-1]

    try:
        yield start
    finally:
        for nginx in started:
            nginx.close()
