"""Debian's headless Chromium through selenium, as every browser test starts it.

One place for the binaries, the skip (or, under CI, the failure) where they are missing, and the
flags: headless, its own profile folder, no network of its own (no component updates, sync or
background requests), a fixed window, and the logs a test reads (``goog:loggingPrefs``).
"""

from __future__ import annotations

import json
import os
import shutil

import pytest

__all__ = ["CHROMIUM", "CHROMEDRIVER", "require_browser", "headless_chrome", "requested_urls"]

CHROMIUM = shutil.which("chromium") or ("/usr/bin/chromium" if os.path.exists("/usr/bin/chromium") else None)
CHROMEDRIVER = shutil.which("chromedriver") or ("/usr/bin/chromedriver" if os.path.exists("/usr/bin/chromedriver")
                                                else None)


def require_browser() -> None:
    """Skip the test where Chromium or its driver is missing (fail under CI: they are set up there)."""
    if CHROMIUM and CHROMEDRIVER:
        return
    missing = ", ".join(n for n, p in (("chromium", CHROMIUM), ("chromedriver", CHROMEDRIVER)) if not p)
    msg = f"browser test needs {missing} (Debian packages chromium and chromium-driver)"
    if os.environ.get("CI"):
        pytest.fail(msg + " — CI is set, so this is a failure, not a skip")
    pytest.skip(msg)


def headless_chrome(profile: str, *, window: str, logs: dict[str, str]):
    """A headless Chromium driven by selenium, its profile in ``profile``, window ``window``
    ("W,H"), the logs ``logs`` (e.g. {"browser": "ALL"}) collected."""
    require_browser()
    webdriver = pytest.importorskip("selenium.webdriver")
    from selenium.webdriver.chrome.service import Service  # (selenium: a test extra)

    options = webdriver.ChromeOptions()
    options.binary_location = CHROMIUM
    for arg in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage", "--no-first-run",
                "--disable-background-networking", "--disable-component-update", "--disable-sync",
                f"--window-size={window}", f"--user-data-dir={profile}"):
        options.add_argument(arg)
    options.set_capability("goog:loggingPrefs", logs)
    return webdriver.Chrome(service=Service(CHROMEDRIVER), options=options)


def requested_urls(driver) -> list[str]:
    """Every URL the browser asked for (page loads, scripts, fetches, images) since the last read of its
    performance log (``logs={"performance": "ALL"}``): Chromium's own network log, whatever the page did."""
    urls = []
    for entry in driver.get_log("performance"):
        message = json.loads(entry["message"])["message"]
        if message.get("method") == "Network.requestWillBeSent":
            urls.append(message["params"]["request"]["url"])
    return urls
