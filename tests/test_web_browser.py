"""The web page and its explorer in real headless Chromium, driven by selenium (Debian's chromium
and chromedriver), on a live service.

* the form: submit a small bifurcation scan, see the job page finish;
* a finished 2-D Lyapunov map and a basin: hovering three chosen pixels shows exactly the
  dataset's values at those indices (read with xarray here);
* clicking a basin pixel shows strobe points equal to ``rayduff_kernels.trajectory`` at that
  initial condition (computed here), "follow this orbit" creates a continuation job seeded from
  that point and draws it over the map, a drag creates a job on the dragged window, and the
  page's URL reopens the same view;
* the readout says an escape time of NaN at a computed point is "none (bounded ...)";
* a progressive refined map shows its first level while the job runs (its later tasks held back,
  tests/hold_chunks.py), the pointer reading that level's points, then the finished map;
* every kind listed by ``GET /processes``: one finished job's page draws an interactive figure;
* no console error anywhere (the browser's log, level SEVERE).

Screenshots of each state are saved under tests/artifacts/ (printed; the README's
docs/explorer.png is one of them, refreshed with ``RAYDUFF_README_SCREENSHOT=1``). Skipped with
a clear message only where chromium or chromedriver is absent; never skipped when CI is set.
"""

from __future__ import annotations

import json
import os

import httpx
import numpy as np
import pytest
import xarray as xr
from selenium.webdriver.common.action_chains import ActionChains
from selenium.webdriver.common.by import By

import damping_map as M
from conftest import REPO, run_job, submit, wait_job
from hold_chunks import server_env
from web_page import artifacts, browser  # noqa: F401  (fixtures: the screenshots' folder, the browser)
from web_page import (at_cell, cell_offset, check_readout, console_errors, kernel_orbit, open_map, periodic_cell, readout,
                      shown_orbit, wait)
from worker.planning import plan
from worker.spec import ScanSpec

#: The double well of the attractor tests (two period-1 attractors at F = 0.1).
WELLS = {"eps": 1.0, "mu": 0.25, "beta": 0.0, "k1": 0.0, "k2": 0.0, "gamma": -1.0, "alpha": 0.0, "lambda": 1.0,
         "Omega": 1.2, "F": 0.1}
WELL_FIG1 = {"alpha": 0.0, "beta": 0.5, "k1": 0.5, "k2": 0.5, "mu": 0.5, "eps": 1.0, "Omega": 1.0, "lambda": 1.0,
             "gamma": -1.0}
QUICK = {"transient_periods": 20, "periods": 20, "check": "none", "duration": "fixed"}
MAPS = {
    "lyapunov": {"axes": {"F": {"start": 0, "stop": 20, "num": 24}, "Omega": {"start": 0.5, "stop": 2.0, "num": 24}},
                 "options": QUICK},
    "basin": {"params": WELLS, "axes": {"x0": {"start": -1.5, "stop": 1.5, "num": 24},
                                        "v0": {"start": -0.8, "stop": 0.8, "num": 24}}},
}
#: One small job of each kind, for its page's figure.
SMALL = {
    "bifurcation": {"axes": {"F": {"start": 0, "stop": 20, "num": 8}}, "options": {**QUICK, "samples": 10}},
    "lyapunov": {"axes": {"F": {"start": 0, "stop": 20, "num": 8}}, "options": QUICK},
    "basin": MAPS["basin"],
    "amplitude": {"params": {"gamma": -1.0, "alpha": 0.0, "beta": 0.5, "k1": 0.5, "k2": 0.5, "mu": 0.5},
                  "axes": {"F": {"start": 0, "stop": 2, "num": 9}},
                  "options": {"sweep_transient_periods": 20, "sweep_average_periods": 5, "hb_steps_per_period": 64}},
    "trajectory": {"axes": {"F": {"values": [5.0, 10.0]}}, "options": {"transient_periods": 10, "periods": 5}},
    # the well of tests/test_service_continuation.py: its x ~ +1 branch in F, its fold in (F, Omega)
    "continuation": {"params": WELL_FIG1, "parameter": "F", "range": [0.0, 1.2], "options": {"check": "bifurcations"},
                     "seeds": [{"from": "state", "x": 1.0, "v": 0.0, "value": 0.0}]},
    "bifurcation_curve": {"params": WELL_FIG1, "parameter": "F", "range": [0.0, 2.0], "bifurcation": "fold",
                          "second_parameter": "Omega", "second_range": [0.85, 1.15], "options": {"check": "bifurcations"},
                          "seeds": [{"from": "state", "x": 1.0, "v": 0.0, "value": 0.0}]},
    "attractors": {"params": {k: v for k, v in WELLS.items() if k != "F"}, "axes": {"F": {"start": 0.05, "stop": 0.15, "num": 3}},
                   "options": {"ic_x0_num": 4, "ic_v0_num": 4}},
}


@pytest.fixture(scope="module")
def maps(live_server):
    """A finished 2-D Lyapunov map and a basin (24 x 24 each), submitted together."""
    ids = {}
    for kind, inputs in MAPS.items():
        r = httpx.post(f"{live_server}/processes/{kind}/execution", json={"inputs": inputs}, timeout=30)
        assert r.status_code == 201, r.text
        ids[kind] = r.json()["jobID"]
    for kind, job in ids.items():
        info = wait_job(live_server, job, timeout=300)
        assert info["status"] == "successful", info
    return ids


def _dataset(url, job_id):
    return xr.open_zarr(f"{url}/jobs/{job_id}/zarr", consolidated=True, zarr_format=3)


@pytest.mark.parametrize("kind", ["lyapunov", "basin"])
def test_hover_reads_the_datasets_values(live_server, maps, browser, artifacts, kind):
    job = maps[kind]
    ds = _dataset(live_server, job).load()
    canvas = open_map(browser, live_server, job)
    n0, n1 = ds["regime"].shape
    cells = [(0, 0), (n0 - 1, n1 // 2), (n0 // 3, n1 - 1)]
    escape = ds["escape_time"].values
    if kind == "lyapunov":  # one point whose orbit stayed bounded and one that escaped, whichever the three are
        cells += [tuple(int(v) for v in np.argwhere(np.isnan(escape))[0]), tuple(int(v) for v in np.argwhere(~np.isnan(escape))[0])]
    for i, j in cells:
        at_cell(browser, canvas, i, j).perform()
        wait(browser, f"return document.querySelector('#readout').dataset.index === '{i},{j}'", 10, f"the readout of {i},{j}")
        check_readout(ds, readout(browser), i, j)
    if kind == "basin":
        shown = readout(browser)
        a = int(ds["attractor"].values[n0 // 3, n1 - 1])
        assert shown["attractor"][0] == str(a)
        if a >= 0:  # the catalogue's name: "A0: period 1"
            assert f"A{a}: period {int(ds['attractor_period'].values[a])}" in shown["attractor"][1]
        # the legend is the catalogue with its shares
        legend = browser.execute_script("return [...document.querySelectorAll('[data-attractor]')].map(e => e.dataset.attractor)")
        assert legend == [str(k) for k in range(int(ds["attractors_found"].values))]
    browser.save_screenshot(str(artifacts / f"explorer-{kind}-hover.png"))
    assert not console_errors(browser)


def test_click_drag_follow_and_the_url(live_server, maps, browser, artifacts):
    job = maps["basin"]
    ds = _dataset(live_server, job).load()
    canvas = open_map(browser, live_server, job)
    i, j = periodic_cell(ds)
    at_cell(browser, canvas, i, j).click().perform()
    xs, vs = shown_orbit(browser)
    ref = kernel_orbit(ds, i, j)  # the orbit at that initial condition, computed here
    np.testing.assert_array_equal(xs, ref["x_strobe"])
    np.testing.assert_array_equal(vs, ref["v_strobe"])
    browser.save_screenshot(str(artifacts / "explorer-basin-orbit.png"))
    if os.environ.get("RAYDUFF_README_SCREENSHOT"):  # the README's picture: the map, its readout and the orbit
        browser.set_window_size(1400, 1500)
        browser.save_screenshot(str(REPO / "docs" / "explorer.png"))
        browser.set_window_size(1400, 1200)

    # the URL reopens the same view: the point (its orbit), the layer
    view_url = browser.current_url
    assert f"point={i}%2C{j}" in view_url or f"point={i},{j}" in view_url
    browser.get("about:blank")
    browser.get(view_url)
    assert np.array_equal(shown_orbit(browser)[0], xs)  # the reopened view's orbit
    assert browser.execute_script("return document.querySelector('#readout').dataset.index") == f"{i},{j}"
    browser.save_screenshot(str(artifacts / "explorer-basin-reopened.png"))

    # follow this orbit: a continuation seeded from that point, in F about the basin's F
    browser.execute_script("document.querySelector('#along').value = 'F';"
                           "document.querySelector('#along-lo').value = '0.05'; document.querySelector('#along-hi').value = '0.15';")
    browser.find_element(By.ID, "follow").click()
    cont = wait(browser, "return document.querySelector('#point-panel').dataset.continuation", 300, "the continuation job")
    info = httpx.get(f"{live_server}/jobs/{cont}/data", timeout=30).json()
    request = json.loads(info["attrs"]["request"])
    n1 = ds["regime"].shape[1]
    assert request["kind"] == "continuation"
    seed = request["inputs"]["seeds"][0]
    assert {k: seed[k] for k in ("from", "job", "point")} == {"from": "job", "job": job, "point": i * n1 + j}
    assert request["inputs"]["parameter"] == "F"
    wait(browser, f"return document.querySelector('[data-overlay=\"{cont}\"]')", 30, "the continuation drawn over the map")
    assert f"overlay={cont}" in browser.current_url
    browser.save_screenshot(str(artifacts / "explorer-basin-follow.png"))

    # a drag from one cell's centre to another's: a new basin job on that window, same resolution
    canvas = browser.find_element(By.ID, "map")
    a, b = (2, 3), (12, 15)
    start, end = cell_offset(browser, canvas, *a), cell_offset(browser, canvas, *b)
    (ActionChains(browser).move_to_element_with_offset(canvas, *start).click_and_hold()
     .move_by_offset(end[0] - start[0], end[1] - start[1]).release().perform())
    zoom = wait(browser, "return document.querySelector('#point-panel').dataset.zoom", 30, "the zoom job")
    axes = json.loads(httpx.get(f"{live_server}/jobs/{zoom}/data", timeout=30).json()["attrs"]["request"])["inputs"]["axes"] \
        if wait_job(live_server, zoom, timeout=300)["status"] == "successful" else None
    assert axes is not None
    x0, v0 = ds["x0"].values, ds["v0"].values
    px = browser.execute_script("return ex.view.frame.area")
    # the window's ends are the two cells' centres, to the pointer's pixel
    tol_x = (x0[-1] - x0[0]) * (len(x0) / (len(x0) - 1)) / px["width"]
    tol_v = (v0[-1] - v0[0]) * (len(v0) / (len(v0) - 1)) / px["height"]
    assert axes["x0"]["num"] == len(x0) and axes["v0"]["num"] == len(v0)
    assert abs(axes["x0"]["start"] - x0[a[0]]) <= tol_x and abs(axes["x0"]["stop"] - x0[b[0]]) <= tol_x
    assert abs(axes["v0"]["start"] - v0[a[1]]) <= tol_v and abs(axes["v0"]["stop"] - v0[b[1]]) <= tol_v
    browser.save_screenshot(str(artifacts / "explorer-basin-drag.png"))
    assert not console_errors(browser)


#: A refined map of 17 x 17 points in 2 levels (tests/damping_map.py): level 1 is every other point of each axis.
REFINED_N = 17
REFINED_LEVEL1 = list(range(0, REFINED_N, 2))


def test_a_refined_map_shows_its_first_level_while_it_runs(server_factory, browser, artifacts, tmp_path):
    """Level 1 drawn (with its values under the pointer) while the job runs, its later tasks held
    back (tests/hold_chunks.py); then, released, the finished map at its full resolution."""
    inputs = M.inputs(REFINED_N, 2, chunk_points=100, refine_lle_tol=10.0)
    later = [t for level in plan(ScanSpec.parse("lyapunov", inputs)).levels[1:] for t in level]
    release, log = tmp_path / "release", tmp_path / "held.log"
    url = server_factory(env=server_env(later, release, log)).url
    try:
        job = submit(url, "lyapunov", inputs)
        browser.get(f"{url}/#/jobs/{job}")
        wait(browser, "const p = document.querySelector('#map-level'); return p && p.dataset.level === '1' && "
                      "document.querySelector('#explorer').dataset.ready === 'true'", 240, "level 1 drawn")
        info = httpx.get(f"{url}/jobs/{job}", timeout=30).json()
        assert info["status"] == "running" and info["level"] == 1 and info["levels"] == 2, info
        assert browser.execute_script("return [ex.view.nx, ex.view.ny]") == [len(REFINED_LEVEL1)] * 2
        assert "level 1 of 2" in browser.find_element(By.ID, "map-level").text
        # the pointer reads level 1's points: the store's values at every other index
        ds = _dataset(url, job).load()
        canvas = browser.find_element(By.ID, "map")
        i, j = 2, 5
        at_cell(browser, canvas, i, j).perform()
        wait(browser, f"return document.querySelector('#readout').dataset.index === '{i},{j}'", 10, "the readout")
        shown = readout(browser)
        at = (REFINED_LEVEL1[i], REFINED_LEVEL1[j])
        assert float(shown["mu"][0]) == float(ds["mu"].values[at[0]]) and float(shown["k1"][0]) == float(ds["k1"].values[at[1]])
        assert float(shown["lle"][0]) == float(ds["lle"].values[at]), (shown["lle"], at)
        browser.save_screenshot(str(artifacts / "explorer-refined-level1.png"))
    finally:
        release.write_text("go\n")
    assert wait_job(url, job, timeout=240)["status"] == "successful"
    wait(browser, "const p = document.querySelector('#map-level'); return p && p.dataset.level === '' && "
                  f"ex.view && ex.view.nx === {REFINED_N}", 60, "the finished map drawn")
    assert browser.execute_script("return ex.view.ny") == REFINED_N
    browser.save_screenshot(str(artifacts / "explorer-refined-final.png"))
    assert not console_errors(browser)


def _small_jobs(url) -> dict[str, str]:
    kinds = [p["id"] for p in httpx.get(f"{url}/processes", timeout=30).json()["processes"]]
    missing = [k for k in kinds if k not in SMALL]
    assert not missing, f"no small job for the kinds {missing}: add one to SMALL"
    ids = {}
    for k in kinds:  # submitted together, waited for after
        r = httpx.post(f"{url}/processes/{k}/execution", json={"inputs": SMALL[k]}, timeout=30)
        assert r.status_code == 201, (k, r.text)
        ids[k] = r.json()["jobID"]
    for k, job in ids.items():
        info = wait_job(url, job, timeout=300)
        assert info["status"] == "successful", (k, info)
    return ids


def test_every_kinds_page_draws_an_interactive_figure(live_server, browser, artifacts):
    jobs = _small_jobs(live_server)
    for kind, job in jobs.items():
        browser.get(f"{live_server}/#/jobs/{job}")
        wait(browser, "const e = document.querySelector('#explorer'); return e && e.dataset.ready === 'true'", 60,
             f"the figure of the {kind} job")
        drawn = browser.execute_script(
            "return [...document.querySelectorAll('#explorer canvas, #explorer svg')].filter(c => c.width > 0 || c.clientWidth > 0).length")
        assert drawn >= 1, kind
        assert not browser.execute_script("return document.querySelector('#explorer .error')"), kind
        browser.save_screenshot(str(artifacts / f"explorer-kind-{kind}.png"))
        errors = console_errors(browser)
        assert not errors, (kind, errors)
    # an overlay: the fold curve over a 2-D lyapunov map of its plane, switchable, named in the URL
    plane = run_job(live_server, "lyapunov", {"params": {k: v for k, v in WELL_FIG1.items() if k != "Omega"},
                                              "axes": {"F": {"start": 0.8, "stop": 1.1, "num": 12},
                                                       "Omega": {"start": 0.85, "stop": 1.15, "num": 12}},
                                              "options": QUICK}, timeout=300)
    curve = jobs["bifurcation_curve"]
    open_map(browser, live_server, plane, f"?overlay={curve}")
    wait(browser, f"return document.querySelector('[data-overlay=\"{curve}\"] input')", 30, "the overlay's switch")
    assert browser.execute_script("return ex.view.overlays.length") == 1
    browser.find_element(By.CSS_SELECTOR, f'[data-overlay="{curve}"] input').click()
    assert browser.execute_script("return ex.view.overlays[0].visible") is False
    browser.save_screenshot(str(artifacts / "explorer-overlay-curve.png"))
    assert not console_errors(browser)


def test_submit_through_the_form_and_see_the_job(live_server, browser):
    base = live_server.rstrip("/")
    browser.get(base + "/")
    wait(browser, "return document.body.dataset.ready === 'true'", 30, "the forms to load")
    browser.find_element(By.ID, "tab-bifurcation").click()
    # defaults come from /processes: the form shows the model's default F-independent parameters
    assert browser.find_element(By.ID, "bifurcation-param-Omega").get_attribute("value") not in ("", None)
    for name, value in (("start", 0), ("stop", 10), ("num", 4)):
        field = browser.find_element(By.ID, f"bifurcation-axis0-{name}")
        field.clear()
        field.send_keys(str(value))
    browser.execute_script("""
        const set = (n, v) => { const e = document.querySelector('#bifurcation-option-' + n); if (e) e.value = v; };
        set('transient_periods', 10); set('periods', 10); set('samples', 5); set('check', 'none');
    """)
    browser.find_element(By.ID, "submit-bifurcation").click()
    job_id = wait(browser, "const m = location.hash.match(/^#\\/jobs\\/([^?]+)/); return m ? m[1] : null", 30, "the job page")
    status = wait(browser, "const s = document.querySelector('#job-status').dataset.status;"
                  "return ['successful', 'failed', 'dismissed'].includes(s) ? s : null", 120, "the job to finish on the page")
    assert status == "successful", browser.find_element(By.ID, "job-message").text
    wait(browser, "const e = document.querySelector('#explorer'); return e && e.dataset.ready === 'true'", 60, "the figure")
    snippet = browser.find_element(By.ID, "job-snippet").get_attribute("textContent")
    assert f"/jobs/{job_id}/zarr" in snippet and "xr.open_zarr" in snippet
    links = browser.execute_script("return [...document.querySelectorAll('#job-links a')].map(a => a.href)")
    assert any(f"/jobs/{job_id}" in h for h in links)
    # the job list on the home page shows it as successful
    browser.get(base + "/#/")
    wait(browser, f"const r = document.querySelector('tr[data-job=\"{job_id}\"] td.status');"
                  "return r && r.textContent === 'successful'", 30, "the job in the list")
    assert not console_errors(browser)
