"""Issue 23, must show 3: in a full browser session against a server with users (sign-in by the
form, a job submitted through the page, its plot, sign-out) the token is in no log line of the
server (uvicorn's access log included) and in no URL: none the browser requested (its network
log), none in its history (Chromium's ``History`` database in the profile, read after it quit),
and the page kept nothing in its storage. Headless Chromium (Debian's /usr/bin/chromium and
/usr/bin/chromedriver) driven by selenium.
"""

from __future__ import annotations

import json
import os
import shutil
import sqlite3
import tempfile

import pytest

from chromium import headless_chrome, requested_urls
from conftest import starts
from service.users import add_user

pytestmark = [pytest.mark.timeout(400), pytest.mark.browser]



@pytest.fixture
@starts("browser")
def chromium(tmp_path):
    profile = tempfile.mkdtemp(prefix="rayduff-chromium-", dir=tmp_path)
    driver = headless_chrome(profile, window="1280,1000", logs={"performance": "ALL"})
    driver.profile = profile
    try:
        yield driver
    finally:
        driver.quit()


def _wait(driver, script, timeout=60, what="condition"):
    from selenium.webdriver.support.ui import WebDriverWait

    return WebDriverWait(driver, timeout, poll_frequency=0.2).until(lambda d: d.execute_script(script),
                                                                   message=f"waiting for {what}")


def test_the_token_is_in_no_log_line_and_no_url(server_factory, chromium, tmp_path):
    users = tmp_path / "users.json"
    token = add_user(users, "alice")
    server = server_factory(env={"RAYDUFF_USERS_FILE": str(users)}, workers=1)
    base = server.url
    driver = chromium
    from selenium.webdriver.common.by import By

    driver.get(base + "/")  # not signed in: the page sends the browser to the form
    _wait(driver, "return location.pathname === '/sign-in'", 20, "the sign-in form")
    driver.find_element(By.ID, "token").send_keys(token)
    driver.find_element(By.ID, "sign-in-submit").click()
    _wait(driver, "return location.pathname === '/' && document.body.dataset.ready === 'true'", 30, "the page")
    session = {c["name"]: c for c in driver.get_cookies()}["rayduff_session"]
    assert session["httpOnly"] and session["sameSite"] == "Strict" and "expiry" in session
    assert session["value"] != token and token not in session["value"]
    assert driver.execute_script("return document.cookie") == ""  # HttpOnly: no script sees it

    # a job through the page's form, its page and its plot
    driver.find_element(By.CSS_SELECTOR, "#tab-bifurcation").click()
    for name, value in (("start", 0), ("stop", 10), ("num", 4)):
        field = driver.find_element(By.CSS_SELECTOR, f"#bifurcation-axis0-{name}")
        field.clear()
        field.send_keys(str(value))
    driver.execute_script("""
        const set = (n, v) => { const e = document.querySelector('#bifurcation-option-' + n); if (e) e.value = v; };
        set('transient_periods', 10); set('periods', 10); set('samples', 5); set('check', 'none');""")
    driver.find_element(By.CSS_SELECTOR, "#submit-bifurcation").click()
    job_id = _wait(driver, "const m = location.hash.match(/^#\\/jobs\\/(.+)$/); return m ? m[1] : null", 30, "the job")
    status = _wait(driver, "const s = document.querySelector('#job-status').dataset.status;"
                           "return ['successful', 'failed', 'dismissed'].includes(s) ? s : null", 180, "the job's end")
    assert status == "successful"
    width = _wait(driver, "const i = document.querySelector('#job-plot');"
                          "return i.complete && i.naturalWidth > 0 ? i.naturalWidth : 0", 60, "the plot")
    assert width > 100
    plot_src = driver.execute_script("return document.querySelector('#job-plot').src")
    assert plot_src.endswith(f"/jobs/{job_id}/plot.png")  # loaded by the <img> itself, with the cookie
    stored = driver.execute_script("return JSON.stringify([Object.entries(localStorage), Object.entries(sessionStorage)])")
    assert json.loads(stored) == [[], []]

    # sign out: the session ends, the page is the form again
    driver.find_element(By.ID, "sign-out-submit").click()
    _wait(driver, "return location.pathname === '/sign-in'", 20, "the form after signing out")
    driver.get(base + "/")
    _wait(driver, "return location.pathname === '/sign-in'", 20, "the form (the session is over)")
    assert "rayduff_session" not in {c["name"] for c in driver.get_cookies()}

    requested = requested_urls(driver)
    assert any(u.endswith("/sign-in") for u in requested) and any(f"/jobs/{job_id}/plot.png" in u for u in requested)
    assert [u for u in requested if token in u] == []
    driver.quit()  # Chromium writes its history out as it quits
    history = os.path.join(driver.profile, "Default", "History")
    copy = tmp_path / "History"
    shutil.copy(history, copy)
    with sqlite3.connect(copy) as db:
        visited = [row[0] for row in db.execute("SELECT url FROM urls")]
    assert any(u.startswith(base) and "/sign-in" in u for u in visited), visited  # the history was written
    assert [u for u in visited if token in u] == []

    log = server.log_text()
    assert "POST /sign-in" in log and f"/jobs/{job_id}/plot.png" in log  # the access log is in it
    assert token not in log
