"""A stdlib HTTP server on a loopback address for a test: a handler class served on a daemon thread.

Used by the tests that need something to fetch from (input references): it listens on loopback
only, on a free port, and is closed by the test that made it.
"""

from __future__ import annotations

import http.server
import threading

__all__ = ["LoopbackHTTP"]


class LoopbackHTTP:
    """``handler`` (a :class:`http.server.BaseHTTPRequestHandler`) served at ``url``."""

    def __init__(self, handler: type[http.server.BaseHTTPRequestHandler], address: str = "127.0.0.1"):
        self.httpd = http.server.ThreadingHTTPServer((address, 0), handler)
        self.httpd.daemon_threads = True
        self.address, self.port = self.httpd.server_address[:2]
        self.url = f"http://{self.address}:{self.port}"
        threading.Thread(target=self.httpd.serve_forever, daemon=True).start()

    def close(self) -> None:
        self.httpd.shutdown()
        self.httpd.server_close()
