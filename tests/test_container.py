"""Issue 13, must show 5: the container image built and its compose stack run, every container on
the host's network (docker-compose.yml with docker-compose.hostnet.yml over it): a scheduler, two
worker replicas and the API with a bearer token; a job submitted from outside reads back over HTTP
with xarray equal to the kernels called directly. Without a token, compose refuses the stack and
the image's default command refuses to start; every socket the stack listens on is on loopback.

Needs what tests/containers.py names (docker, its daemon, a compose implementation, a base
image); where one is missing the test skips, except in CI (``CI`` set), where it fails.
"""

from __future__ import annotations

import json
import os
import secrets
import time
import warnings

import httpx
import numpy as np
import pytest
import xarray as xr
import yaml

import rayduff_kernels as rk
from conftest import REPO, free_port
from containers import listening, require_docker, run, wait_for_workers

# Time budget. Measured here (2 cores shared with other engineers' tests): 44 s with the image's
# layers cached and the machine quiet, 73-119 s at load 6-8 (stack start-up 53-91 s of it: the
# workers run at nice 10, so loading the kernels competes badly); building the layers on a new
# base image 112 s quiet (the build 73 s, pip downloading every dependency), 241 s at load 6.5
# (the build 178 s).
BUDGET_S = 480
pytestmark = [pytest.mark.timeout(BUDGET_S), pytest.mark.container]

BASE_FILE = REPO / "docker-compose.yml"
HOSTNET_FILE = REPO / "docker-compose.hostnet.yml"


def hostnet_config(compose: list[str], project: str, env: dict) -> dict:
    """docker-compose.yml with docker-compose.hostnet.yml over it, as one configuration.

    The API's published ``ports`` are dropped: under host networking Docker would discard them,
    and docker-compose 1.29 refuses the combination (the override can only add ports).
    """
    out = run([*compose, "-p", project, "-f", str(BASE_FILE), "-f", str(HOSTNET_FILE), "config"], env, 60).stdout
    doc = yaml.safe_load(out)
    for service in doc["services"].values():
        service.pop("ports", None)
    return doc


def test_image_and_compose_stack_serve_a_job(tmp_path):
    compose, base = require_docker()

    tag = secrets.token_hex(4)
    project, image = f"rayduff-test-{tag}", f"rayduff:test-{tag}"
    token = secrets.token_urlsafe(16)
    ports = {"RAYDUFF_SCHEDULER_PORT": free_port(), "RAYDUFF_SCHEDULER_HTTP_PORT": free_port(),
             "RAYDUFF_API_PORT": free_port()}
    env = {**os.environ, "RAYDUFF_TOKEN": token, "RAYDUFF_BASE_IMAGE": base, "RAYDUFF_IMAGE": image,
           "RAYDUFF_WORKERS": "2", **{k: str(v) for k, v in ports.items()}}
    url = f"http://127.0.0.1:{ports['RAYDUFF_API_PORT']}"
    auth = {"Authorization": f"Bearer {token}"}
    times = {}

    # the image, through the compose file's own build section (base image argument, host network)
    t0 = time.monotonic()
    run([*compose, "-p", project, "-f", str(BASE_FILE), "build", "scheduler"], env, BUDGET_S - 120)
    times["build"] = time.monotonic() - t0

    # no unauthenticated API on every interface: compose refuses to start without a token, and so
    # does the image's own default command
    no_token = {k: v for k, v in env.items() if k != "RAYDUFF_TOKEN"}
    refused = run([*compose, "-p", project, "-f", str(BASE_FILE), "config"], no_token, 60, check=False)
    assert refused.returncode != 0 and "RAYDUFF_TOKEN" in refused.stdout + refused.stderr, refused
    refused = run(["docker", "run", "--rm", "--network", "none", image], no_token, 60, check=False)
    assert refused.returncode == 2 and "RAYDUFF_TOKEN" in refused.stderr, refused

    doc = hostnet_config(compose, project, env)
    services = doc["services"]
    assert set(services) == {"scheduler", "worker", "api"}
    assert all(s["network_mode"] == "host" and s["image"] == image for s in services.values())
    assert services["worker"]["deploy"]["replicas"] == 2
    assert services["api"]["environment"]["RAYDUFF_TOKEN"] == token
    merged = tmp_path / "hostnet.yml"
    merged.write_text(yaml.safe_dump(doc))
    stack = [*compose, "-p", project, "-f", str(merged)]
    try:
        t0 = time.monotonic()
        run([*stack, "up", "-d", "--no-build"], env, 180)
        health = wait_for_workers(url, 2, timeout=120)
        times["up"] = time.monotonic() - t0
        assert health["scheduler"] == f"tcp://127.0.0.1:{ports['RAYDUFF_SCHEDULER_PORT']}"
        workers = run([*stack, "ps", "-q", "worker"], env, 60).stdout.split()
        assert len(workers) == 2  # two replicas of one service, each one dask worker
        assert len({a.rsplit(":", 1)[1] for a in health["worker_addresses"]}) == 2

        # the API needs the token; everything of the stack listens on loopback only
        assert httpx.get(url + "/processes", timeout=10).status_code == 401
        all_ids = run([*stack, "ps", "-q"], env, 60).stdout.split()
        sockets = listening(all_ids)
        assert ("127.0.0.1", ports["RAYDUFF_API_PORT"]) in sockets
        assert ("127.0.0.1", ports["RAYDUFF_SCHEDULER_PORT"]) in sockets
        assert {ip for ip, _ in sockets} == {"127.0.0.1"}, sockets

        # a job from outside, read back over HTTP with xarray
        t0 = time.monotonic()
        inputs = {"axes": {"F": {"start": 0.0, "stop": 2.0, "num": 8}},
                  "options": {"transient_periods": 20, "periods": 30, "chunk_points": 2}}
        r = httpx.post(f"{url}/processes/lyapunov/execution", json={"inputs": inputs}, headers=auth, timeout=30)
        assert r.status_code == 201, r.text
        job_id = r.json()["jobID"]
        info = {}
        while time.monotonic() - t0 < 120:
            info = httpx.get(f"{url}/jobs/{job_id}", params={"wait": 30}, headers=auth, timeout=40).json()
            if info["status"] in ("successful", "failed", "dismissed"):
                break
        assert info["status"] == "successful", info
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            ds = xr.open_zarr(f"{url}/jobs/{job_id}/zarr", storage_options={"headers": auth}).load()
        times["job"] = time.monotonic() - t0
        direct = rk.simulate({"F": np.linspace(0, 2, 8)}, rk.ScanOptions(transient_periods=20, periods=30, samples=1))
        assert ds.sizes == {"F": 8}
        for name in ("lle", "lle2", "regime", "period", "resolved"):
            np.testing.assert_array_equal(ds[name].values, direct[name], err_msg=name)
        np.testing.assert_array_equal(ds.F.values, np.linspace(0, 2, 8))
        print(f"container test stages (s): {json.dumps({k: round(v, 1) for k, v in times.items()})}")
    except BaseException:
        logs = run([*stack, "logs", "--no-color", "--tail", "40"], env, 60, check=False)
        print(logs.stdout[-8000:], logs.stderr[-2000:])
        raise
    finally:
        t0 = time.monotonic()
        run([*stack, "down", "-v", "--remove-orphans", "-t", "10"], env, 120, check=False)
        print(f"container test: stack down in {time.monotonic() - t0:.1f} s")
        # --no-prune keeps the untagged layers below, the build cache of the next run
        run(["docker", "rmi", "--no-prune", image], env, 60, check=False)
