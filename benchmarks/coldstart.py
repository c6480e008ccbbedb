"""A new user's first minutes: fresh clone, fresh venv, empty numba cache, the README's install
command and ``rayduff serve``; seconds to ``/health`` and to the README quickstart's job successful.

    python benchmarks/coldstart.py [--repo PATH] [--timeout 900]

Steps, each timed:

1. ``git clone`` of ``--repo`` (default: this checkout; what is committed, as a new user gets it);
2. ``python3 -m venv`` and the README's install command in it, run as written (the one indented
   line ending in ``&& rayduff serve``, without that last part: the way .ci/run reads it);
3. the README's serve command (``rayduff serve``) in the clone, on a free loopback port, with an
   empty data folder and an empty ``NUMBA_CACHE_DIR`` (a clone has no compiled kernels beside its
   sources either): seconds from the start until ``/health`` answers 200, and what it says then;
4. the README quickstart's request (the Quickstart section's first ``curl -X POST`` to a
   process KIND, its ``-d`` body), submitted as soon as ``/health`` answers
   (with ``fresh``: benchmarks/_harness.py): seconds from the start until it is successful;
   and when ``/health`` first says ``"kernels": "ready"``.

Goal of issue 20 on this 2-core machine: ``/health`` <= 30 s, quickstart job <= 90 s. The
install step is reported but not counted in either (it depends on pip's cache and the network).

Measured (see the closing note of issue 20 for the figures of the commit that added this file).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shlex
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import httpx

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _harness import REPO, free_port, submit  # noqa: E402


def readme_commands(readme: str) -> tuple[str, str]:
    """(install, serve) from the README's one indented line ``INSTALL && rayduff serve``."""
    lines = [line[4:] for line in readme.splitlines() if re.match(r"^    \S.* && rayduff serve$", line)]
    if len(lines) != 1:
        raise SystemExit(f"README.md: expected one indented line ending in '&& rayduff serve', found {len(lines)}")
    install, _, serve = lines[0].rpartition(" && ")
    return install, serve


def quickstart_request(readme: str) -> tuple[str, dict]:
    """(kind, inputs) of the Quickstart section's first ``curl -X POST .../processes/KIND/... -d '...'``."""
    section = readme.split("## Quickstart", 1)[1]
    m = re.search(r"/processes/(\w+)/\w+.*?-d '(\{.*?\})'", section, flags=re.S)
    if m is None:
        raise SystemExit("README.md: no curl POST with a -d body in the Quickstart section")
    return m.group(1), json.loads(m.group(2))["inputs"]


def timed(cmd: str, cwd: Path, env: dict, log: Path) -> float:
    t0 = time.monotonic()
    with open(log, "wb") as out:
        rc = subprocess.run(["bash", "-c", cmd], cwd=cwd, env=env, stdout=out, stderr=subprocess.STDOUT).returncode
    if rc != 0:
        raise SystemExit(f"{cmd!r} failed ({rc}); its log: {log}\n{log.read_text()[-3000:]}")
    return time.monotonic() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repo", type=Path, default=REPO)
    ap.add_argument("--timeout", type=float, default=900.0, help="seconds the quickstart job may take at most")
    args = ap.parse_args()

    work = Path(tempfile.mkdtemp(prefix="rayduff-coldstart-"))
    clone, venv, cache, data = work / "clone", work / "venv", work / "numba-cache", work / "data"
    cache.mkdir()
    result: dict = {"work": str(work)}
    t0 = time.monotonic()
    subprocess.run(["git", "clone", "--quiet", str(args.repo), str(clone)], check=True)
    result["clone_s"] = round(time.monotonic() - t0, 1)
    readme = (clone / "README.md").read_text()
    install, serve = readme_commands(readme)
    kind, inputs = quickstart_request(readme)
    result["commit"] = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=clone, capture_output=True,
                                      text=True).stdout.strip()

    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
    env = {k: v for k, v in os.environ.items() if not k.startswith(("NUMBA_", "RAYDUFF_", "VIRTUAL_ENV", "PYTHON"))}
    env.update(PATH=f"{venv}/bin:{env['PATH']}", VIRTUAL_ENV=str(venv))
    result["install_s"] = round(timed(install, clone, env, work / "install.log"), 1)
    result["install_command"] = install

    port = free_port()
    url = f"http://127.0.0.1:{port}"
    serve_env = {**env, "NUMBA_CACHE_DIR": str(cache), "RAYDUFF_PORT": str(port), "RAYDUFF_DATA_DIR": str(data),
                 "RAYDUFF_HOST": "127.0.0.1"}
    log = open(work / "serve.log", "wb")
    start = time.monotonic()
    proc = subprocess.Popen(["bash", "-c", "exec " + serve], cwd=clone, env=serve_env, stdout=log,
                            stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, start_new_session=True)
    try:
        with httpx.Client(base_url=url, timeout=60) as client:
            first = None
            while time.monotonic() - start < args.timeout:
                if proc.poll() is not None:
                    raise SystemExit(f"{serve!r} exited {proc.returncode}:\n{(work / 'serve.log').read_text()[-3000:]}")
                try:
                    r = client.get("/health", timeout=5)
                    if r.status_code == 200:
                        first = r.json()
                        break
                except httpx.HTTPError:
                    pass
                time.sleep(0.2)
            if first is None:
                raise SystemExit("/health never answered")
            result["health_s"] = round(time.monotonic() - start, 1)
            result["health_kernels"] = first.get("kernels")
            job = submit(client, kind, inputs)
            ready_s = None
            while time.monotonic() - start < args.timeout:
                info = client.get(f"/jobs/{job}", params={"wait": 1}).json()
                if ready_s is None and client.get("/health").json().get("kernels") == "ready":
                    ready_s = round(time.monotonic() - start, 1)
                if info["status"] in ("successful", "failed", "dismissed"):
                    break
            result["quickstart"] = f"{kind} {json.dumps(inputs)}"
            result["quickstart_status"] = info["status"]
            result["quickstart_s"] = round(time.monotonic() - start, 1)
            while ready_s is None and time.monotonic() - start < args.timeout:
                if client.get("/health").json().get("kernels") == "ready":
                    ready_s = round(time.monotonic() - start, 1)
                time.sleep(0.5)
            result["kernels_ready_s"] = ready_s
            health = client.get("/health").json()
            result["warmup"] = {w: s["finished"] for w, s in health.get("warmup", {}).items()}
    finally:
        os.killpg(proc.pid, 15)
        proc.wait(timeout=60)
        log.close()
    lines = [line for line in (work / "serve.log").read_text().splitlines() if "kernels" in line]
    result["serve_log_kernel_lines"] = lines
    result["goal_met"] = result["health_s"] <= 30 and result["quickstart_s"] <= 90 and \
        result["quickstart_status"] == "successful"
    print(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
