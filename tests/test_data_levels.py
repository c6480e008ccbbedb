"""The web page's data route presents a refined map's levels: ``GET /jobs/{id}/data?level=k``.

On a finished refined Lyapunov map (tests/damping_map.py, 3 levels), the manifest and every
array asked at level k are the store read with xarray (undecoded, as the route sends it) on that
level's lattice: every ``2**(levels - k)``-th index of each axis and the last one, written out
here rather than taken from worker/lattice.py. Bad levels get a 4xx problem+json: 0 (below the
first), a level on a job that is not refined.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest
import xarray as xr

import damping_map as M
from conftest import run_job

pytestmark = pytest.mark.timeout(300)

N, LEVELS = 17, 3
#: The lattice of each level on an axis of N = 17 points: strides 4, 2, 1 (the last index always in).
LATTICE = {1: [0, 4, 8, 12, 16], 2: list(range(0, 17, 2)), 3: list(range(17))}


@pytest.fixture(scope="module")
def refined(live_server) -> str:
    return run_job(live_server, "lyapunov", M.inputs(N, LEVELS, chunk_points=100, refine_lle_tol=10.0), timeout=240)


def stored(url: str, job: str) -> xr.Dataset:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return xr.open_zarr(f"{url}/jobs/{job}/zarr", consolidated=True, mask_and_scale=False).load()


def array(api, job: str, name: str, level: int | None) -> np.ndarray:
    r = api.get(f"/jobs/{job}/data/{name}", params={"level": level} if level else None)
    assert r.status_code == 200, r.text
    shape = tuple(int(n) for n in r.headers["rayduff-shape"].split(",") if n)
    return np.frombuffer(r.content, dtype=np.dtype(r.headers["rayduff-dtype"]).newbyteorder("<")).reshape(shape)


@pytest.mark.parametrize("level", [1, 2])
def test_a_level_is_the_stores_lattice_of_that_level(live_server, api, refined, level):
    ds = stored(live_server, refined)
    idx = LATTICE[level]
    m = api.get(f"/jobs/{refined}/data", params={"level": level}).json()
    assert m["level"] == level and m["levels"] == LEVELS and m["status"] == "successful"
    assert m["dims"] == {"mu": len(idx), "k1": len(idx)}
    for axis in ("mu", "k1"):
        assert m["coords"][axis]["values"] == ds[axis].values[idx].tolist()
    names = [n for n, v in ds.data_vars.items() if v.dims == ("mu", "k1")]
    assert {"lle", "regime", "computed", "escape_time"} <= set(names)
    for name in names:
        got = array(api, refined, name, level)
        assert got.dtype == ds[name].dtype, name
        np.testing.assert_array_equal(got, ds[name].values[np.ix_(idx, idx)], err_msg=name)
    # a coarse level of a finished map holds computed points only where its lattice does
    assert m["variables"]["lle"]["shape"] == [len(idx), len(idx)]


def test_the_last_level_and_no_level_are_the_whole_map(live_server, api, refined):
    ds = stored(live_server, refined)
    for level in (None, LEVELS):
        m = api.get(f"/jobs/{refined}/data", params={"level": level} if level else None).json()
        assert m["level"] is None and m["dims"] == {"mu": N, "k1": N}
        np.testing.assert_array_equal(array(api, refined, "lle", level), ds["lle"].values)


def test_bad_levels_are_problems(api, refined):
    r = api.get(f"/jobs/{refined}/data", params={"level": 0})
    assert r.status_code == 422 and r.headers["content-type"].startswith("application/problem+json"), r.text
    plain = run_job(api.base_url.__str__().rstrip("/"), "lyapunov",
                    {"axes": {"F": {"values": [0.5, 1.0]}}, "options": {"duration": "fixed", "transient_periods": 2,
                                                                         "periods": 4}})
    for path in (f"/jobs/{plain}/data", f"/jobs/{plain}/data/lle"):
        r = api.get(path, params={"level": 1})
        assert r.status_code == 422, r.text
        assert r.headers["content-type"].startswith("application/problem+json")
        assert "not a refined map" in r.json()["detail"]
