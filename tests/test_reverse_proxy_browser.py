"""Must show 5 (issue 23, the browser part): the web page used in a real browser (headless
Chromium) through the reverse proxy under the path prefix ``/rayduff`` (tests/reverse_proxy.py:
nginx on loopback, the service with ``--root-path /rayduff`` and users, so the page signs in).

What a user does and sees, from the proxy's URL only: the page sends them to the sign-in form
under the prefix, they sign in (the session cookie scoped to the prefix), open a basin map from
the job list, hover three pixels (the readout is exactly the dataset's values there, read with
xarray through the proxy), click a point (its orbit, a job the page submits through the prefix,
equals ``rayduff_kernels.trajectory`` computed here), reopen the page's URL (the same point and
orbit), and sign out (back at the form under the prefix). No console error, and no request
escaped the prefix: every URL the browser asked for (its network log) starts with the proxy's
origin and ``/rayduff/``, and so does every request nginx saw (its access log), none a 404.
Screenshots under tests/artifacts/ (``proxy-*.png``).
"""

from __future__ import annotations

import time
import warnings

import httpx
import numpy as np
import pytest
import xarray as xr
from selenium.common.exceptions import NoSuchElementException, StaleElementReferenceException
from selenium.webdriver.common.by import By

from chromium import requested_urls
from double_well_dop853 import WELLS
from reverse_proxy import PREFIX, proxied  # noqa: F401  (proxied: the fixture)
from service.users import add_user
from web_page import artifacts, browser  # noqa: F401  (fixtures: the screenshots' folder, the browser)
from web_page import at_cell, check_readout, console_errors, kernel_orbit, periodic_cell, readout, shown_orbit, wait

pytestmark = [pytest.mark.timeout(400)]

#: A basin of the double well at F = 0.1 (two period-1 attractors), small: 16 x 16 initial conditions.
BASIN = {"params": {**WELLS, "F": 0.1}, "axes": {"x0": {"start": -1.5, "stop": 1.5, "num": 16},
                                                  "v0": {"start": -0.8, "stop": 0.8, "num": 16}}}
#: The schemes of URLs that are no request to any server: the page's own data: and blob: images, and
#: Chromium's own pages (chrome://, its new-tab page as it starts).
LOCAL = ("data:", "blob:", "about:", "chrome:")


def _sign_in(driver, base, token):
    driver.get(base + "/")  # not signed in: the page sends the browser to the form, under the prefix
    wait(driver, f"return location.pathname === '{PREFIX}/sign-in'", 30, "the sign-in form under the prefix")
    driver.find_element(By.ID, "token").send_keys(token)
    driver.find_element(By.ID, "sign-in-submit").click()
    wait(driver, f"return location.pathname === '{PREFIX}/' && document.body.dataset.ready === 'true'", 30,
         "the page after signing in")


def _click_when_listed(driver, selector, timeout=30.0):
    """Click ``selector`` in the job list once it is there (the list is drawn anew every second: a
    row found may be replaced before the click lands, so find it again)."""
    deadline = time.monotonic() + timeout
    while True:
        try:
            return driver.find_element(By.CSS_SELECTOR, selector).click()
        except (NoSuchElementException, StaleElementReferenceException):
            if time.monotonic() > deadline:
                raise
            time.sleep(0.2)


def test_the_web_page_works_through_the_proxy_under_a_prefix(proxied, browser, artifacts, tmp_path):
    users = tmp_path / "users.json"
    token = add_user(users, "alice")
    server, nginx = proxied(env={"RAYDUFF_USERS_FILE": str(users)})
    origin = f"http://127.0.0.1:{nginx.plain}"
    base = origin + PREFIX
    auth = {"Authorization": f"Bearer {token}"}

    # a basin map of alice's, submitted through the proxy; the page waits for it with her
    r = httpx.post(f"{base}/processes/basin/execution", json={"inputs": BASIN}, headers=auth, timeout=60)
    assert r.status_code == 201, r.text
    job = r.json()["jobID"]

    _sign_in(browser, base, token)
    browser.save_screenshot(str(artifacts / "proxy-signed-in.png"))
    session = {c["name"]: c for c in browser.get_cookies()}["rayduff_session"]
    assert session["path"] == PREFIX + "/" and session["httpOnly"]

    # the job from the list: its page under the prefix, its map drawn once it is done
    _click_when_listed(browser, f'tr[data-job="{job}"] a')
    status = wait(browser, "const s = document.querySelector('#job-status').dataset.status;"
                           "return ['successful', 'failed', 'dismissed'].includes(s) ? s : null", 300, "the job's end")
    assert status == "successful", browser.find_element(By.ID, "job-message").text
    wait(browser, "const e = document.querySelector('#explorer'); return e && e.dataset.ready === 'true'", 60, "the map")
    assert browser.current_url == f"{base}/#/jobs/{job}"
    snippet = browser.find_element(By.ID, "job-snippet").get_attribute("textContent")
    assert f"{base}/jobs/{job}/zarr" in snippet  # the store's address a user copies: the proxy's
    links = browser.execute_script("return [...document.querySelectorAll('#job-links a')].map(a => a.href)")
    assert links and all(h.startswith(base + "/") for h in links), links

    # hover: the readout is the dataset's values there, read with xarray through the proxy
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ds = xr.open_zarr(f"{base}/jobs/{job}/zarr", storage_options={"headers": auth}, consolidated=True,
                          zarr_format=3).load()
    canvas = browser.find_element(By.ID, "map")
    n0, n1 = ds["regime"].shape
    for i, j in [(0, 0), (n0 - 1, n1 // 2), (n0 // 3, n1 - 1)]:
        at_cell(browser, canvas, i, j).perform()
        wait(browser, f"return document.querySelector('#readout').dataset.index === '{i},{j}'", 10, f"the readout of {i},{j}")
        check_readout(ds, readout(browser), i, j)
    browser.save_screenshot(str(artifacts / "proxy-hover.png"))

    # a click: the point's orbit, a trajectory job the page submits through the prefix, as computed here
    i, j = periodic_cell(ds)
    at_cell(browser, canvas, i, j).click().perform()
    xs, vs = shown_orbit(browser)
    ref = kernel_orbit(ds, i, j)
    np.testing.assert_array_equal(xs, ref["x_strobe"])
    np.testing.assert_array_equal(vs, ref["v_strobe"])
    browser.save_screenshot(str(artifacts / "proxy-orbit.png"))
    submitted = [uri for port, method, uri, code in nginx.requests() if method == "POST" and code in (200, 201)]
    assert f"{PREFIX}/processes/trajectory/execution" in submitted, submitted

    # the page's URL, under the prefix, reopens the same view: the point and its orbit
    view = browser.current_url
    assert view.startswith(f"{base}/#/jobs/{job}?") and (f"point={i}%2C{j}" in view or f"point={i},{j}" in view), view
    browser.get("about:blank")
    browser.get(view)
    assert np.array_equal(shown_orbit(browser)[0], xs)
    assert browser.execute_script("return document.querySelector('#readout').dataset.index") == f"{i},{j}"
    browser.save_screenshot(str(artifacts / "proxy-reopened.png"))

    # sign out: back at the form under the prefix, the session over
    browser.find_element(By.ID, "sign-out-submit").click()
    wait(browser, f"return location.pathname === '{PREFIX}/sign-in'", 30, "the form after signing out")
    assert "rayduff_session" not in {c["name"] for c in browser.get_cookies()}
    assert httpx.get(f"{base}/jobs", cookies={"rayduff_session": session["value"]}).status_code == 401

    assert not console_errors(browser)
    # nothing escaped the prefix: not in the browser's network log, not at the proxy
    asked = [u for u in requested_urls(browser) if not u.startswith(LOCAL)]
    assert any(u.endswith(f"/jobs/{job}/data") for u in asked), asked  # the log has the page's own requests
    assert [u for u in asked if not u.startswith(base + "/")] == []
    seen = nginx.requests()
    assert {(m, u) for _, m, u, _ in seen} >= {("POST", f"{PREFIX}/sign-in"), ("POST", f"{PREFIX}/sign-out")}
    assert [row for row in seen if row[0] != nginx.plain or not row[2].startswith(PREFIX + "/")] == []
    # none missing (but the chunks xarray read here that the store lacks: zarr's fill value) and no server error
    store = f"{PREFIX}/jobs/{job}/zarr/"
    assert [row for row in seen if (row[3] == 404 and not row[2].startswith(store)) or row[3] >= 500] == []
