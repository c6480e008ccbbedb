"""Issue 20, must show 5: the README runs as written. Every command block of README.md's "In
containers" section is run verbatim by bash, and then its Quickstart (the curl block and the Python
example) against that stack with the token, with real values asserted: the bifurcation job ends
successful, its dataset has the expected shape, no orbit escapes, and the period-doubling cascade
the Quickstart names is there (doublings at F = 0.45408 and 0.46474, chaos past F = 0.46832, as
tests/test_continuation_cascade.py locates them); the Python example's Lyapunov map reads back over
HTTP with the token's header, and not without it. The later block (ps, logs, down) runs in a shell
without the token, which compose finds in the README's ``.env``; a token that breaks the rule stops
the API with exit status 2, no restart, and one line in ``docker-compose logs api``.

What the test substitutes, only through variables the README's commands themselves read (their text
is not changed):

* ``COMPOSE_FILE``: the stack on the host's network, as tests/test_container.py runs it (CI's docker
  daemon has no bridge): docker-compose.yml with docker-compose.hostnet.yml over it, merged as that
  file's header says, into the scratch folder, the API's token left as docker-compose.yml's own
  ``${RAYDUFF_TOKEN:?...}`` so that the README's ``.env`` supplies it (and compose reads ``.env``
  from the compose file's folder, which is the folder the commands run in);
* ``COMPOSE_PROJECT_NAME`` and (baked into the merged file) the image's tag: this test's own;
* ``RAYDUFF_API_PORT`` (and the scheduler's ports, in the merged file): free ports;
  ``RAYDUFF_URL``: that API.

The commands run in a scratch folder, not in the checkout, so the README's ``.env`` and ``bif.png``
never land in anyone's working tree. Needs what tests/test_container.py needs, and Debian's
``docker-compose`` itself (the README's command); where one is missing the test skips, except in CI.
"""

from __future__ import annotations

import os
import re
import secrets
import shutil
import subprocess
import sys
import time
import warnings
from pathlib import Path

import httpx
import numpy as np
import pytest
import xarray as xr
import yaml

from conftest import REPO, free_port
from containers import BASE_CANDIDATES, base_image, compose_command, ok, unavailable
from test_container import BASE_FILE, hostnet_config

# Time budget. Measured here (2 cores shared with other engineers, load 2-3), the image built from
# nothing but the base image: 199 s in all, of which the README's first block with the curl
# quickstart 152 s (the build by its `up -d --build` most of it; seconds with the layers that
# tests/test_container.py leaves cached), the Python example 27 s, ps/logs/down 6 s, the bad token
# 10 s.
BUDGET_S = 600
pytestmark = pytest.mark.timeout(BUDGET_S)

README = REPO / "README.md"
#: what `rayduff serve` says, and nothing else, when a setting breaks its rule (exit status 2)
TOKEN_RULE = "rayduff serve: token: must be at least 8 characters, without spaces"
#: the period doublings of the Quickstart's cascade (tests/test_continuation_cascade.py)
PD_1_2, PD_2_4, ACCUMULATION = 0.4540826135, 0.4647438799, 0.46832
#: where the Quickstart's chaos gives way to a period-3 orbit (rayduff_kernels.simulate, this grid)
PERIOD_3 = 0.4776


def section(name: str) -> str:
    text = README.read_text()
    m = re.search(rf"^## {re.escape(name)}\n(.*?)(?=^## |\Z)", text, flags=re.S | re.M)
    assert m, f"README.md has no section '## {name}'"
    return m.group(1)


def command_blocks(text: str) -> list[str]:
    """The indented (4-space) code blocks of a stretch of Markdown, each as its text unindented
    (fenced blocks left out)."""
    blocks, current = [], []
    for line in re.sub(r"^```.*?^```$", "", text, flags=re.S | re.M).splitlines() + [""]:
        if line.startswith("    ") and (current or not line.strip() == ""):
            current.append(line[4:])
        elif current:
            blocks.append("\n".join(current) + "\n")
            current = []
    return blocks


def python_blocks(text: str) -> list[str]:
    return re.findall(r"```python\n(.*?)```", text, flags=re.S)


def test_readme_blocks_are_what_this_test_and_ci_read():
    """No docker needed: the blocks the container test runs are there, and .ci/run's two greps
    (one install-and-serve line, one install-and-pytest line) still find exactly one line each."""
    start, later = command_blocks(section("In containers"))
    assert "> .env" in start and "docker-compose up -d --build" in start and "RAYDUFF_TOKEN" in start
    assert [ln.split()[:2] for ln in later.splitlines()] == [["docker-compose", "ps"], ["docker-compose", "logs"],
                                                               ["docker-compose", "down"]]
    quick = section("Quickstart")
    (curl,) = command_blocks(quick)
    assert curl.count('-H "Authorization: Bearer $RAYDUFF_TOKEN"') == 5  # every request sends the token
    (example,) = python_blocks(quick)[:1]
    assert "token=token" in example and 'storage_options={"headers": headers}' in example
    lines = README.read_text().splitlines()
    assert len([ln for ln in lines if re.match(r"^    \S.* && rayduff serve$", ln)]) == 1
    assert len([ln for ln in lines if re.match(r"^    \S.*pip install .*\[test\].* && python3 -m pytest", ln)]) == 1


def bash(script: str, cwd: Path, env: dict, timeout: float) -> subprocess.CompletedProcess:
    """``script`` run by bash as written, stopping at the first command that fails (``-e``, ``pipefail``)."""
    p = subprocess.run(["bash", "-e", "-o", "pipefail", "-c", script], cwd=cwd, env=env, capture_output=True,
                       text=True, timeout=timeout, stdin=subprocess.DEVNULL)
    assert p.returncode == 0, f"README commands exited {p.returncode}:\n{script}\n--- stdout\n" \
                              f"{p.stdout[-4000:]}\n--- stderr\n{p.stderr[-4000:]}"
    return p


def container_state(project: str, service: str) -> dict:
    ids = subprocess.run(["docker", "ps", "-aq", "--filter", f"label=com.docker.compose.project={project}",
                          "--filter", f"label=com.docker.compose.service={service}"],
                         capture_output=True, text=True, check=True).stdout.split()
    assert len(ids) == 1, (project, service, ids)
    fmt = "{{.State.Status}} {{.State.ExitCode}} {{.RestartCount}} {{.HostConfig.RestartPolicy.Name}}"
    status, code, restarts, policy = subprocess.run(["docker", "inspect", "-f", fmt, ids[0]], capture_output=True,
                                                    text=True, check=True).stdout.split()
    return {"status": status, "exit_code": int(code), "restarts": int(restarts), "policy": policy}


def log_lines(output: str) -> list[str]:
    """What the containers printed, from ``docker-compose logs --no-color`` (``name | line``)."""
    return [ln.split("|", 1)[1].strip() for ln in output.splitlines() if "|" in ln]


@pytest.mark.container
def test_readme_container_section_and_quickstart_run_as_written(tmp_path):
    if not shutil.which("docker"):
        unavailable("no docker command (Debian package docker.io)")
    if not ok("docker", "info"):
        unavailable("the docker daemon does not answer (dockerd not running?)")
    if compose_command() != ["docker-compose"]:
        unavailable("no docker-compose, the README's command (Debian package docker-compose)")
    if not shutil.which("curl"):
        unavailable("no curl, which the README's commands use")
    base = base_image()
    if base is None:
        unavailable(f"no base image ({' or '.join(BASE_CANDIDATES)}; .ci/base-image makes the first)")

    start, later = command_blocks(section("In containers"))
    (curl,) = command_blocks(section("Quickstart"))
    example = python_blocks(section("Quickstart"))[0]

    tag = secrets.token_hex(4)
    project, image = f"rayduff-readme-{tag}", f"rayduff:readme-{tag}"
    ports = {"RAYDUFF_SCHEDULER_PORT": free_port(), "RAYDUFF_SCHEDULER_HTTP_PORT": free_port(),
             "RAYDUFF_API_PORT": free_port()}
    url = f"http://127.0.0.1:{ports['RAYDUFF_API_PORT']}"
    work = tmp_path / "readme"
    work.mkdir()
    merged = work / "hostnet.yml"
    # the environment of a user's shell: no token, no compose settings of the developer's own
    clean = {k: v for k, v in os.environ.items()
             if not k.startswith(("RAYDUFF_", "COMPOSE_")) or k == "RAYDUFF_BASE_IMAGE"}
    env = {**clean, "COMPOSE_FILE": str(merged), "COMPOSE_PROJECT_NAME": project, "RAYDUFF_URL": url,
           **{k: str(v) for k, v in ports.items()}}
    times: dict[str, float] = {}

    # the host-network stack as one file (as test_container runs it), with this test's image and ports;
    # the token is docker-compose.yml's own expression again, for the README's .env to supply
    doc = hostnet_config(["docker-compose"], project, {**env, "RAYDUFF_TOKEN": "placeholder-" + tag,
                                                       "RAYDUFF_BASE_IMAGE": base, "RAYDUFF_IMAGE": image})
    token_expr = yaml.safe_load(BASE_FILE.read_text())["services"]["api"]["environment"]["RAYDUFF_TOKEN"]
    assert token_expr.startswith("${RAYDUFF_TOKEN:?")
    doc["services"]["api"]["environment"]["RAYDUFF_TOKEN"] = token_expr
    assert doc["services"]["api"]["restart"] == "no", "a refused setting must stop the API, not loop"
    merged.write_text(yaml.safe_dump(doc))
    replicas = int(doc["services"]["worker"]["deploy"]["replicas"])
    bad_project = project + "-badtoken"
    try:
        # ---- the README's first block, then its Quickstart, in one shell (as a user runs them)
        t0 = time.monotonic()
        out = bash(start + curl + 'printf "\\nREADME-JOB=%s\\n" "$job"\n', work, env, BUDGET_S - 150)
        times["start and quickstart (build included)"] = time.monotonic() - t0
        dotenv = work / ".env"
        assert dotenv.stat().st_mode & 0o777 == 0o600, oct(dotenv.stat().st_mode)
        (token,) = re.findall(r"^RAYDUFF_TOKEN=(\S+)$", dotenv.read_text(), flags=re.M)
        assert len(token) >= 8
        auth = {"Authorization": f"Bearer {token}"}
        health = httpx.get(url + "/health", timeout=10).json()
        assert health["workers"] == replicas == 2, health
        assert httpx.get(url + "/jobs", timeout=10).status_code == 401  # the README's token is the one in use
        assert httpx.get(url + "/jobs", headers=auth, timeout=10).status_code == 200

        job = re.findall(r"^README-JOB=(\S+)$", out.stdout, flags=re.M)[-1]
        info = httpx.get(f"{url}/jobs/{job}", params={"wait": 60}, headers=auth, timeout=70).json()
        assert info["status"] == "successful", info
        assert (work / "bif.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert f"/jobs/{job}/zarr" in out.stdout  # the results' links were printed
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            ds = xr.open_zarr(f"{url}/jobs/{job}/zarr", storage_options={"headers": auth}).load()
        assert ds.sizes["F"] == 200 and ds.sizes["sample"] == 100, ds.sizes
        np.testing.assert_allclose(ds.F.values, np.linspace(0.44, 0.48, 200))
        F, regime, period = ds.F.values, ds.regime.values, ds.period.values
        assert (regime != 0).all(), f"escaped at F = {F[regime == 0]}"
        first = {p: F[(regime == 1) & (period == p)].min() for p in (2, 4)}
        assert abs(first[2] - PD_1_2) < 0.001 and abs(first[4] - PD_2_4) < 0.001, first
        assert F[(regime == 1) & (period == 1)].max() < PD_1_2 + 0.001
        chaotic = F[regime == 3]
        assert len(chaotic) >= 20 and chaotic.min() > ACCUMULATION - 0.001, chaotic
        assert abs(F[(regime == 1) & (period == 3)].min() - PERIOD_3) < 0.001  # the chaos ends in period 3
        bounded_x = ds.x.values[regime == 1]
        assert np.isfinite(bounded_x).all() and np.abs(bounded_x).max() < 3  # orbits in the well

        # ---- the Python example, from the same shell's environment (the token exported there)
        t0 = time.monotonic()
        py_env = {**env, "RAYDUFF_TOKEN": token, "MPLBACKEND": "Agg", "PYTHONPATH": str(REPO)}
        check = ("\nprint('README-LLE', job.id, ds.lle.shape, int((ds.regime > 0).sum()),"
                 " int((ds.regime == 3).sum()))\n")
        py = subprocess.run([sys.executable, "-c", example + check], cwd=work, env=py_env, capture_output=True,
                            text=True, timeout=240, stdin=subprocess.DEVNULL)
        assert py.returncode == 0, py.stderr[-3000:]
        times["python example"] = time.monotonic() - t0
        lyap, shape, bounded, chaos = re.search(r"README-LLE (\S+) \((\d+, \d+)\) (\d+) (\d+)", py.stdout).groups()
        assert shape == "60, 30" and int(bounded) > 0.8 * 1800 and int(chaos) > 50, py.stdout
        # without the header, the protected store does not open
        with pytest.raises(Exception), warnings.catch_warnings():
            warnings.simplefilter("ignore")
            xr.open_zarr(f"{url}/jobs/{lyap}/zarr").load()

        # ---- the README's later block, from a shell without the token (compose reads .env)
        t0 = time.monotonic()
        assert "RAYDUFF_TOKEN" not in env
        later_out = bash(later, work, env, 180)
        times["ps, logs, down"] = time.monotonic() - t0
        ps = later_out.stdout
        assert len(re.findall(rf"^{re.escape(project)}_worker_\d+ .* Up\b", ps, flags=re.M)) == replicas, ps
        assert re.search(rf"^{re.escape(project)}_api_1 .* Up\b", ps, flags=re.M), ps
        assert "Uvicorn running on http://127.0.0.1:" in later_out.stdout  # `logs api`
        left = subprocess.run(["docker", "ps", "-aq", "--filter", f"label=com.docker.compose.project={project}"],
                              capture_output=True, text=True, check=True).stdout.split()
        assert left == [], f"`docker-compose down` left containers: {left}"

        # ---- a token that breaks the rule: the API stops with one line and is not restarted
        t0 = time.monotonic()
        bad = tmp_path / "badtoken"
        bad.mkdir()
        shutil.copy(merged, bad / "hostnet.yml")
        (bad / ".env").write_text("RAYDUFF_TOKEN=SECRET\n")  # the README's example before issue 20
        bad_env = {**env, "COMPOSE_FILE": str(bad / "hostnet.yml"), "COMPOSE_PROJECT_NAME": bad_project}
        up = subprocess.run(["docker-compose", "up", "-d", "--no-build", "--no-deps", "api"], cwd=bad, env=bad_env,
                            capture_output=True, text=True, timeout=120, stdin=subprocess.DEVNULL)
        assert up.returncode == 0, up.stdout + up.stderr
        deadline, state = time.monotonic() + 60, {}
        while time.monotonic() < deadline:
            state = container_state(bad_project, "api")
            if state["status"] == "exited":
                break
            time.sleep(0.5)
        time.sleep(5)  # long enough for a restart policy to have started it again
        state = container_state(bad_project, "api")
        logs = subprocess.run(["docker-compose", "logs", "--no-color", "api"], cwd=bad, env=bad_env,
                              capture_output=True, text=True, timeout=60)
        said = log_lines(logs.stdout)
        assert state == {"status": "exited", "exit_code": 2, "restarts": 0, "policy": "no"}, (state, said[-20:])
        assert said == [TOKEN_RULE], logs.stdout + logs.stderr
        times["bad token"] = time.monotonic() - t0
        print("README container test stages (s):", {k: round(v, 1) for k, v in times.items()})
    except BaseException:
        logs = subprocess.run(["docker-compose", "logs", "--no-color", "--tail", "40"], cwd=work,
                              env={**env, "RAYDUFF_TOKEN": "cleanup-" + tag}, capture_output=True, text=True,
                              timeout=60)
        print(logs.stdout[-8000:], logs.stderr[-2000:])
        raise
    finally:
        for name, folder in ((project, work), (bad_project, tmp_path / "badtoken")):
            compose_file = folder / "hostnet.yml"
            if compose_file.exists():
                subprocess.run(["docker-compose", "down", "-v", "--remove-orphans", "-t", "10"], cwd=folder,
                               env={**env, "COMPOSE_FILE": str(compose_file), "COMPOSE_PROJECT_NAME": name,
                                    "RAYDUFF_TOKEN": "cleanup-" + tag},
                               capture_output=True, timeout=120)
        # --no-prune keeps the untagged layers below, the build cache of the next run
        subprocess.run(["docker", "rmi", "--no-prune", image], capture_output=True, timeout=60)
