"""The web page in a selenium-driven Chromium, as the browser tests use it: waiting on the page,
its console's errors, and its explorer's 2-D map under the pointer (a cell's pixel, the readout
there, a clicked point's orbit) checked against the job's dataset read with xarray and the
kernels computed here. Shared by tests/test_web_browser.py and tests/test_reverse_proxy_browser.py.
"""

from __future__ import annotations

import json
import math
import shutil
import tempfile

import numpy as np
import pytest
from selenium.webdriver.common.action_chains import ActionChains
from selenium.webdriver.common.by import By
from selenium.webdriver.support.ui import WebDriverWait

import rayduff_kernels as rk
from chromium import headless_chrome
from conftest import REPO, starts
from worker.kinds.trajectory import Trajectory

__all__ = ["ARTIFACTS", "artifacts", "browser", "console_errors", "wait", "open_map", "at_cell", "cell_offset", "readout", "point_params",
           "check_readout", "periodic_cell", "shown_orbit", "kernel_orbit"]

#: Where the browser tests keep their screenshots (ignored by git).
ARTIFACTS = REPO / "tests" / "artifacts"


@pytest.fixture(scope="module")
def artifacts():
    """The screenshots' folder (made, and printed once per module)."""
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    print(f"\nscreenshots: {ARTIFACTS}")
    return ARTIFACTS


@pytest.fixture
@starts("browser")
def browser():
    """A headless Chromium with its console log and its network log (:func:`chromium.requested_urls`)."""
    profile = tempfile.mkdtemp(prefix="rayduff-chromium-")
    driver = headless_chrome(profile, window="1400,1200", logs={"browser": "ALL", "performance": "ALL"})
    try:
        yield driver
    finally:
        driver.quit()
        shutil.rmtree(profile, ignore_errors=True)


def console_errors(driver) -> list[dict]:
    """The console's errors (level SEVERE) since the last read of the browser's log."""
    return [e for e in driver.get_log("browser") if e["level"] == "SEVERE"]


def wait(driver, script, timeout=60.0, what="condition"):
    """The first truthy value of ``script`` run in the page, polled; a timeout fails naming ``what``."""
    try:
        return WebDriverWait(driver, timeout, poll_frequency=0.2).until(lambda d: d.execute_script(script))
    except Exception as exc:
        raise AssertionError(f"timed out after {timeout} s waiting for {what}; console: {driver.get_log('browser')}") from exc


def open_map(driver, url, job_id, query=""):
    """Job ``job_id``'s page at ``url`` (the service's root; ``query``: the view's, "?point=..."), once its map is drawn."""
    driver.get(f"{url}/#/jobs/{job_id}{query}")
    wait(driver, "const e = document.querySelector('#explorer'); return e && e.dataset.ready === 'true'", 60,
          "the map to be drawn")
    return driver.find_element(By.ID, "map")


def at_cell(driver, canvas, i, j):
    """Pointer actions moved to the centre of cell (i, j) (offsets from the canvas's centre)."""
    dx, dy = cell_offset(driver, canvas, i, j)
    return ActionChains(driver).move_to_element_with_offset(canvas, dx, dy)


def cell_offset(driver, canvas, i, j) -> tuple[int, int]:
    """The offset of cell (i, j)'s centre from the canvas element's centre (its border included), in whole pixels."""
    p = driver.execute_script("const c = ex.view.cellCentre(arguments[0], arguments[1]), cv = ex.view.canvas;"
                              "return {x: c.x + cv.clientLeft, y: c.y + cv.clientTop}", i, j)
    w, h = canvas.size["width"], canvas.size["height"]
    return int(round(p["x"] - w / 2)), int(round(p["y"] - h / 2))


def readout(driver) -> dict[str, tuple[str, str]]:
    """The readout's rows: name -> (the value as data, the text shown)."""
    return driver.execute_script(
        "const out = {}; for (const r of document.querySelectorAll('#readout tr')) "
        "out[r.dataset.name] = [r.dataset.value, r.querySelector('td').textContent]; return out")


def point_params(ds, i, j):
    """The model's fields at point (i, j) of a 2-D map: its coordinates there, the fixed values elsewhere."""
    dims = ds["regime"].dims
    out = {}
    for f in rk.FIELD_NAMES:
        out[f] = float(ds[f].values[(i, j)[dims.index(f)]]) if f in dims else float(ds.attrs[f])
    return out


def check_readout(ds, shown, i, j):
    """The readout ``shown`` is exactly ``ds``'s values at point (i, j): every field, every variable of the map."""
    dims = ds["regime"].dims
    for name, value in point_params(ds, i, j).items():
        assert float(shown[name][0]) == value, (name, shown[name], value)
    checked = 0
    for name, var in ds.data_vars.items():
        if var.dims != dims:
            continue
        expected = float(var.values[i, j])
        got, text = shown[name]
        if math.isnan(expected):
            assert got in ("missing", "NaN"), (name, got)
            if name == "escape_time":  # every point of a finished map is known: NaN there is "bounded"
                assert text.startswith("none (bounded"), text
        else:
            assert float(got) == expected, (name, got, expected)
        meanings = var.attrs.get("flag_meanings")
        if meanings and not math.isnan(expected):
            assert meanings.split()[list(var.attrs["flag_values"]).index(int(expected))] in text, (name, text)
        checked += 1
    assert checked >= 8  # lle, lle2, lle_stderr, div_mean, regime, period, escape_time, resolved (+ a basin's own)


def periodic_cell(ds):
    """A basin's point whose orbit settled on a periodic attractor, away from the edges."""
    regime, attractor = ds["regime"].values, ds["attractor"].values
    n0, n1 = regime.shape
    for i in range(n0 // 4, n0):
        for j in range(n1 // 4, n1):
            if regime[i, j] == 1 and attractor[i, j] >= 0:
                return i, j
    raise AssertionError("no periodic point in the basin")


def shown_orbit(driver) -> tuple[np.ndarray, np.ndarray]:
    """The strobe points (x, v) of the orbit the page drew for the clicked point, once drawn."""
    wait(driver, "const o = document.querySelector('#orbit'); return o && o.dataset.strobeX", 120, "the clicked point's orbit")
    got = driver.execute_script("const o = document.querySelector('#orbit'); return [o.dataset.strobeX, o.dataset.strobeV]")
    return np.array(json.loads(got[0])), np.array(json.loads(got[1]))


def kernel_orbit(ds, i, j) -> dict:
    """The orbit at point (i, j) of map ``ds``, computed here: the map's integration options, 300 periods
    (what the page asks for a click)."""
    options = json.loads(ds.attrs["options"])
    scan = {k: options[k] for k in Trajectory.scan_options if k in options}
    return rk.trajectory(point_params(ds, i, j), scan, periods=300, points_per_period=32)
