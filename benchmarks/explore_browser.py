"""The explorer in headless Chromium on a 512 x 512 Lyapunov map: hover latency and click-to-orbit.

Issue 22, must show 2: on a warm service, hover answers within 50 ms on a 512 x 512 map, and a
click's orbit (300 periods) is drawn within 1.5 s of the click. This script starts a service
(loopback, ``--workers`` workers, every worker's kernels compiled before anything is timed:
benchmarks/_harness.py), computes the map (``fresh``, so computed, not served; its options are
cheap on purpose and printed: a fixed window of 5 + 10 periods, no half-step check), opens its job
page in Debian's headless Chromium through selenium and measures, in the page, with
``performance.now()``:

* ``hover``: a mousemove dispatched on the map's canvas at a pixel (``--hovers`` pixels spread over
  the map) to the readout naming that pixel's cell: ``handler`` when the readout's DOM holds the
  values (the listener is synchronous), ``painted`` after the next frame (``requestAnimationFrame``
  then a task: the readout on screen). Each readout is checked against the dataset read with
  xarray (lle, regime, escape time at the cell the pointer's position falls in);
* ``click``: a press and release on a cell (``--clicks`` cells where the map's orbit stays
  bounded, so that each orbit runs its whole 300 periods) to the orbit drawn (``#orbit`` carries
  its trajectory job and strobe points, then a frame). Every click is a different cell, so each is
  a new trajectory job; each one's statusInfo is checked to be computed, not served from the
  result cache. The first click is timed like the others and listed first in ``clicks_s``.

It prints one JSON line: the figures (median and max), the targets, the map's options, the
machine's load averages and core count before and after.

    PYTHONPATH=. python benchmarks/explore_browser.py [--size 512] [--hovers 50] [--clicks 5] [--workers 2]

Measured on this project's shared 2-core machine (2 workers, niced; load averages 2.9-3.6),
512 x 512: hover handler median 0.7 ms, max 6.3 ms; painted median 11.8 ms, max 27.1 ms (50
pixels); click to orbit drawn median 0.40 s, max 0.50 s, the first click 0.39 s (5 clicks).
Before worker/warmup.py imported the task code, a run (load 2.6-5.2) had its first click at
1.11 s, the others 0.29-0.56 s. The map computed in about 20 s; the page opened in 6-8 s.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

import httpx
import numpy as np
import xarray as xr

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))  # this checkout, not an installed copy

from _harness import Server, check_computed, submit, wait  # noqa: E402

#: The map's integration: cheap on a shared 2-core machine (the page's speed does not depend on it).
MAP_OPTIONS = {"duration": "fixed", "transient_periods": 5, "periods": 10, "check": "none"}
HOVER_TARGET_S, CLICK_TARGET_S = 0.050, 1.5

#: In the page: the canvas position (client coordinates) of the canvas pixel (px, py).
CLIENT_OF = """
const cv = ex.view.canvas, r = cv.getBoundingClientRect();
const client = (px, py) => [r.left + cv.clientLeft + px * cv.clientWidth / cv.width,
                            r.top + cv.clientTop + py * cv.clientHeight / cv.height];
"""

#: One hover: a synthetic mousemove at client pixel (x, y); the readout's index and the times (ms).
HOVER = """
const [x, y, done] = arguments;
const cv = ex.view.canvas, readout = document.querySelector('#readout');
const t0 = performance.now();
cv.dispatchEvent(new MouseEvent('mousemove', {clientX: x, clientY: y, bubbles: true}));
const handler = performance.now() - t0;
const values = {};
for (const row of readout.querySelectorAll('tr')) values[row.dataset.name] = row.dataset.value;
requestAnimationFrame(() => setTimeout(() => done({handler, painted: performance.now() - t0,
  index: readout.dataset.index, values}), 0));
"""

#: One click at client pixel (x, y): press on the canvas, release on the window (MapView's click);
#: the time from the release to the orbit drawn.
CLICK = """
const [x, y, done] = arguments;
const cv = ex.view.canvas;
const before = document.querySelector('#orbit') && document.querySelector('#orbit').dataset.job;
const opts = {clientX: x, clientY: y, bubbles: true, button: 0};
cv.dispatchEvent(new MouseEvent('mousedown', opts));
const t0 = performance.now();
window.dispatchEvent(new MouseEvent('mouseup', opts));
const poll = () => {
  const o = document.querySelector('#orbit'), s = document.querySelector('#point-status');
  if (s && s.classList.contains('error')) return done({error: s.textContent});
  if (performance.now() - t0 > 60000) return done({error: `no orbit within 60 s; status: ${s ? s.textContent : "none"}`});
  if (o && o.dataset.job && o.dataset.job !== before && o.dataset.strobeV)
    return requestAnimationFrame(() => setTimeout(() => done({ms: performance.now() - t0, job: o.dataset.job,
      index: document.querySelector('#readout').dataset.index}), 0));
  requestAnimationFrame(poll);
};
poll();
"""


def map_inputs(n: int) -> dict:
    return {"axes": {"F": {"start": 0.0, "stop": 20.0, "num": n}, "Omega": {"start": 0.5, "stop": 2.0, "num": n}},
            "options": MAP_OPTIONS}


def chromium(profile: str):
    """Debian's headless Chromium through selenium (its own profile folder; no network of its own)."""
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    options.binary_location = shutil.which("chromium") or "/usr/bin/chromium"
    for arg in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage", "--no-first-run",
                "--disable-background-networking", "--disable-component-update", "--disable-sync",
                "--window-size=1400,1200", f"--user-data-dir={profile}"):
        options.add_argument(arg)
    driver = webdriver.Chrome(service=Service(shutil.which("chromedriver") or "/usr/bin/chromedriver"), options=options)
    driver.set_script_timeout(120)
    return driver


def open_map(driver, url: str, job: str) -> dict:
    """The job page with its map drawn; the plot area (canvas pixels) and the canvas's size."""
    driver.get(f"{url}/#/jobs/{job}")
    deadline = time.monotonic() + 300
    while not driver.execute_script("const e = document.querySelector('#explorer'); return e && e.dataset.ready === 'true'"):
        if time.monotonic() > deadline:
            raise TimeoutError("the map was not drawn within 300 s")
        time.sleep(0.2)
    return driver.execute_script("return {area: ex.view.frame.area, nx: ex.view.nx, ny: ex.view.ny}")


def hover_pixels(area: dict, count: int, seed: int = 1) -> list[tuple[float, float]]:
    """``count`` canvas pixels spread over the plot area (not on a cell's edge: a pixel's centre)."""
    rng = np.random.default_rng(seed)
    # a pixel in from the edges: the pointer's whole client pixel may lie up to a pixel before it
    xs = area["left"] + rng.integers(1, int(area["width"]) - 1, count) + 0.5
    ys = area["top"] + rng.integers(1, int(area["height"]) - 1, count) + 0.5
    return list(zip(xs.tolist(), ys.tolist()))


def cell_of(area: dict, n: tuple[int, int], px: float, py: float) -> tuple[int, int] | None:
    """The cell (i, j) under canvas pixel (px, py): the cells tile the plot area, j upwards;
    None outside it."""
    u, w = (px - area["left"]) / area["width"], 1 - (py - area["top"]) / area["height"]
    if not (0 <= u < 1 and 0 < w <= 1):
        return None
    return min(n[0] - 1, int(u * n[0])), min(n[1] - 1, int(w * n[1]))


def same(shown: str, expected: float) -> bool:
    return shown == "NaN" if np.isnan(expected) else float(shown) == expected


def pointer(driver, px: float, py: float) -> tuple[tuple[int, int], tuple[float, float]]:
    """The whole client pixel a real pointer over canvas pixel (px, py) reports (MouseEvent
    coordinates are integers), and the canvas position that client pixel is at."""
    x, y = driver.execute_script(CLIENT_OF + "return client(arguments[0], arguments[1]).map(Math.floor)", px, py)
    cx, cy = driver.execute_script(
        CLIENT_OF + "return [(arguments[0] - r.left - cv.clientLeft) * cv.width / cv.clientWidth,"
                    "(arguments[1] - r.top - cv.clientTop) * cv.height / cv.clientHeight]", x, y)
    return (x, y), (cx, cy)


def measure_hovers(driver, ds: xr.Dataset, geometry: dict, count: int) -> list[dict]:
    area, n = geometry["area"], (geometry["nx"], geometry["ny"])
    out = []
    for px, py in hover_pixels(area, count):
        (x, y), (cx, cy) = pointer(driver, px, py)
        r = driver.execute_async_script(HOVER, x, y)
        i, j = cell_of(area, n, cx, cy)  # inside: the pixels are a pixel in from the edges
        if r["index"] != f"{i},{j}":
            raise AssertionError(f"pointer at canvas ({cx}, {cy}): the readout shows cell {r['index']}, not {i},{j}")
        for name in ("lle", "regime", "escape_time"):
            expected = float(ds[name].values[i, j])
            if not same(r["values"][name], expected):
                raise AssertionError(f"cell {i},{j}: readout {name} = {r['values'][name]}, dataset {expected}")
        out.append(r)
    return out


def bounded(ds: xr.Dataset) -> np.ndarray:
    """Where the map found the orbit bounded (escape time NaN at a known point)."""
    return np.isnan(ds["escape_time"].values) & (ds["regime"].values > 0)


def click_targets(driver, ds: xr.Dataset, geometry: dict, count: int) -> list[tuple[tuple[int, int], tuple[int, int]]]:
    """``count`` (client pixel, cell) pairs spread over the map, each cell one whose orbit the
    map found bounded: the cell is the one the pointer's whole pixel falls in."""
    area, n = geometry["area"], (geometry["nx"], geometry["ny"])
    ok = bounded(ds)
    cells = np.argwhere(ok)
    out = []
    for k in np.linspace(0, len(cells) - 1, 4 * count).astype(int):
        c = driver.execute_script("return ex.view.cellCentre(arguments[0], arguments[1])", *map(int, cells[k]))
        xy, (cx, cy) = pointer(driver, c["x"], c["y"])
        cell = cell_of(area, n, cx, cy)
        if cell is not None and ok[cell] and cell not in [t[1] for t in out]:
            out.append((xy, cell))
    if len(out) < count:
        raise AssertionError(f"only {len(out)} bounded cells to click")
    return out[:: max(1, len(out) // count)][:count]


def measure_clicks(driver, client: httpx.Client, targets) -> list[dict]:
    out = []
    for (x, y), (i, j) in targets:
        r = driver.execute_async_script(CLICK, x, y)
        if "error" in r:
            raise AssertionError(f"click on {i},{j}: {r['error']}")
        if r["index"] != f"{i},{j}":
            raise AssertionError(f"clicked cell {i},{j}, the page opened {r['index']}")
        check_computed(client.get(f"/jobs/{r['job']}").json())  # a new trajectory, computed
        out.append(r)
    return out


def summary(values_s: list[float], target: float) -> dict:
    return {"median_s": round(statistics.median(values_s), 4), "max_s": round(max(values_s), 4), "n": len(values_s),
            "target_s": target}


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--size", type=int, default=512, help="points along each axis of the map")
    ap.add_argument("--hovers", type=int, default=50)
    ap.add_argument("--clicks", type=int, default=5)
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args(argv)
    load_before = os.getloadavg()
    profile = tempfile.mkdtemp(prefix="rayduff-bench-chromium-")
    with Server(args.workers) as srv, httpx.Client(base_url=srv.url, timeout=60) as c:
        t0 = time.perf_counter()
        job = submit(c, "lyapunov", map_inputs(args.size))
        wait(c, job)
        map_s = time.perf_counter() - t0
        ds = xr.open_zarr(f"{srv.url}/jobs/{job}/zarr", consolidated=True).load()
        driver = chromium(profile)
        try:
            t0 = time.perf_counter()
            geometry = open_map(driver, srv.url, job)
            page_s = time.perf_counter() - t0
            hovers = measure_hovers(driver, ds, geometry, args.hovers)
            clicks = measure_clicks(driver, c, click_targets(driver, ds, geometry, args.clicks))
        finally:
            driver.quit()
            shutil.rmtree(profile, ignore_errors=True)
    result = {
        "benchmark": "explore_browser", "map": {"kind": "lyapunov", "shape": [args.size, args.size],
                                                 "axes": map_inputs(args.size)["axes"], "options": MAP_OPTIONS,
                                                 "compute_s": round(map_s, 1)},
        "page_open_s": round(page_s, 2),
        "hover_handler": summary([h["handler"] / 1000 for h in hovers], HOVER_TARGET_S),
        "hover_painted": summary([h["painted"] / 1000 for h in hovers], HOVER_TARGET_S),
        "click_to_orbit": summary([k["ms"] / 1000 for k in clicks], CLICK_TARGET_S),
        "clicks_s": [round(k["ms"] / 1000, 3) for k in clicks],
        "orbit": {"kind": "trajectory", "periods": 300, "points_per_period": 32},
        "workers": args.workers, "cores": os.cpu_count(),
        "load_before": [round(v, 2) for v in load_before], "load_after": [round(v, 2) for v in os.getloadavg()],
    }
    print(json.dumps(result))
    return result


if __name__ == "__main__":
    main()
