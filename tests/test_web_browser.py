"""The web page in real headless Chromium, driven over the W3C WebDriver protocol.

Start the server (the ``live_server`` fixture), open ``/``, fill the bifurcation form with a
small scan, submit it, wait on the job page until the status reads successful, and check that
the plot image loaded (``naturalWidth > 0``).

Chromium is driven by chromedriver through the tiny WebDriver client below (httpx, no selenium).
Skipped with a clear message only where chromium or chromedriver is absent; never skipped when
the environment variable CI is set (the test fails instead).
"""

from __future__ import annotations

import os
import shutil
import socket
import subprocess
import tempfile
import time

import httpx
import pytest

from conftest import starts

CHROMIUM = shutil.which("chromium") or ("/usr/bin/chromium" if os.path.exists("/usr/bin/chromium") else None)
CHROMEDRIVER = shutil.which("chromedriver") or ("/usr/bin/chromedriver" if os.path.exists("/usr/bin/chromedriver") else None)
CHROME_ARGS = [
    "--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
    "--disable-component-update", "--disable-sync", "--no-first-run", "--disable-dev-shm-usage",
    "--window-size=1280,1000",
]


def _require_browser():
    if CHROMIUM and CHROMEDRIVER:
        return
    missing = ", ".join(n for n, p in (("chromium", CHROMIUM), ("chromedriver", CHROMEDRIVER)) if not p)
    msg = f"browser test needs {missing} (Debian packages chromium and chromium-driver)"
    if os.environ.get("CI"):
        pytest.fail(msg + " — CI is set, so this is a failure, not a skip")
    pytest.skip(msg)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class WebDriver:
    """Just enough of the W3C WebDriver protocol: a session, navigation, elements, scripts."""

    ELEMENT = "element-6066-11e4-a52e-4f735466cecf"

    def __init__(self):
        self.port = _free_port()
        self.profile = tempfile.mkdtemp(prefix="rayduff-chromium-")
        self.proc = subprocess.Popen([CHROMEDRIVER, f"--port={self.port}"],
                                     stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        self.http = httpx.Client(base_url=f"http://127.0.0.1:{self.port}", timeout=60)
        deadline = time.monotonic() + 20
        while True:
            try:
                if self.http.get("/status").json()["value"].get("ready"):
                    break
            except (httpx.HTTPError, ValueError, KeyError):
                pass
            if time.monotonic() > deadline or self.proc.poll() is not None:
                self.close()
                raise RuntimeError("chromedriver did not start")
            time.sleep(0.1)
        caps = {"capabilities": {"alwaysMatch": {
            "browserName": "chrome",
            "goog:chromeOptions": {"binary": CHROMIUM, "args": CHROME_ARGS + [f"--user-data-dir={self.profile}"]},
        }}}
        value = self._call("POST", "/session", caps)
        self.session = value["sessionId"]

    def _call(self, method, path, body=None):
        r = self.http.request(method, path, json=body if body is not None else ({} if method == "POST" else None))
        data = r.json()
        value = data.get("value")
        if r.status_code >= 400 or (isinstance(value, dict) and "error" in value):
            raise RuntimeError(f"WebDriver {method} {path}: {value}")
        return value

    def cmd(self, method, path, body=None):
        return self._call(method, f"/session/{self.session}{path}", body)

    def get(self, url):
        self.cmd("POST", "/url", {"url": url})

    def js(self, script, *args):
        return self.cmd("POST", "/execute/sync", {"script": script, "args": list(args)})

    def find(self, css):
        return self.cmd("POST", "/element", {"using": "css selector", "value": css})[self.ELEMENT]

    def click(self, css):
        self.cmd("POST", f"/element/{self.find(css)}/click")

    def type(self, css, text):
        el = self.find(css)
        self.cmd("POST", f"/element/{el}/clear")
        self.cmd("POST", f"/element/{el}/value", {"text": str(text)})

    def wait_for(self, script, timeout=60.0, what="condition", *args):
        deadline = time.monotonic() + timeout
        last = None
        while time.monotonic() < deadline:
            last = self.js(script, *args)
            if last:
                return last
            time.sleep(0.2)
        raise AssertionError(f"timed out after {timeout} s waiting for {what} (last: {last!r})")

    def close(self):
        try:
            if getattr(self, "session", None):
                self._call("DELETE", f"/session/{self.session}")
        except Exception:
            pass
        self.http.close()
        self.proc.terminate()
        try:
            self.proc.wait(10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
        shutil.rmtree(self.profile, ignore_errors=True)


@pytest.fixture
@starts("browser")
def browser():
    _require_browser()
    driver = WebDriver()
    try:
        yield driver
    finally:
        driver.close()


def test_submit_through_the_form_and_see_the_plot(live_server, browser):
    base = live_server.rstrip("/")
    browser.get(base + "/")
    browser.wait_for("return document.body.dataset.ready === 'true'", 30, "the forms to load")
    browser.click("#tab-bifurcation")
    # defaults come from /processes: the form shows the model's default F-independent parameters
    assert browser.js("return document.querySelector('#bifurcation-param-Omega').value") not in ("", None)
    browser.type("#bifurcation-axis0-start", 0)
    browser.type("#bifurcation-axis0-stop", 10)
    browser.type("#bifurcation-axis0-num", 4)
    browser.js("""
        const set = (n, v) => { const e = document.querySelector('#bifurcation-option-' + n); if (e) e.value = v; };
        set('transient_periods', 10); set('periods', 10); set('samples', 5); set('check', 'none');
    """)
    browser.click("#submit-bifurcation")
    job_id = browser.wait_for(
        "const m = location.hash.match(/^#\\/jobs\\/(.+)$/); return m ? m[1] : null", 30, "the job page")
    status = browser.wait_for(
        "const s = document.querySelector('#job-status').dataset.status;"
        "return ['successful', 'failed', 'dismissed'].includes(s) ? s : null", 120, "the job to finish on the page")
    assert status == "successful", browser.js("return document.querySelector('#job-message').textContent")
    width = browser.wait_for(
        "const i = document.querySelector('#job-plot'); return i.complete && i.naturalWidth > 0 ? i.naturalWidth : 0",
        60, "the plot image to load")
    assert width > 100
    snippet = browser.js("return document.querySelector('#job-snippet').textContent")
    assert f"/jobs/{job_id}/zarr" in snippet and "xr.open_zarr" in snippet
    links = browser.js("return [...document.querySelectorAll('#job-links a')].map(a => a.href)")
    assert any(f"/jobs/{job_id}" in h for h in links)
    # the job list on the home page shows it as successful
    browser.get(base + "/#/")
    browser.wait_for(f"const r = document.querySelector('tr[data-job=\"{job_id}\"] td.status');"
                     "return r && r.textContent === 'successful'", 30, "the job in the list")
