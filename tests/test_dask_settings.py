"""The embedded cluster's dask settings (service/dask_settings.py): its workers run without the
dashboard-only diagnostics, its scheduler gives a worker a task only for a free thread, and a
value the user set through dask's own configuration wins."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from conftest import REPO

pytestmark = [pytest.mark.timeout(180), pytest.mark.live]  # each test starts an Executor (a LocalCluster)

PROBE = r"""
import json, sys
from service.config import Settings
from service.executor import Executor
from service.ledger import Ledger

settings = Settings.from_env({}, data_dir=sys.argv[1], workers=1)
ex = Executor(settings, Ledger(settings.ledger_path))
ex.start()
try:
    def read():
        import dask.config
        return [dask.config.get(k) for k in ("distributed.worker.profile.enabled", "distributed.admin.tick.interval",
                                              "distributed.admin.system-monitor.interval",
                                              "distributed.worker.memory.monitor-interval")]
    saturation = ex.client.run_on_scheduler(lambda dask_scheduler: dask_scheduler.WORKER_SATURATION)
    print(json.dumps(list(ex.client.run(read).values())[0] + [saturation]))
finally:
    ex.stop()
"""


def _worker_config(tmp_path, env_extra):
    env = {k: v for k, v in os.environ.items() if not k.startswith("DASK_")}
    env.update(env_extra)
    out = subprocess.run([sys.executable, "-c", PROBE, str(tmp_path)], cwd=REPO, env=env, capture_output=True,
                         text=True, timeout=150)
    assert out.returncode == 0, out.stderr[-3000:]
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_embedded_workers_run_without_dashboard_diagnostics_unless_the_user_says(tmp_path):
    # distributed's own defaults are True, 20ms, 500ms, 100ms (distributed.yaml), and the
    # scheduler's worker-saturation 1.1
    assert _worker_config(tmp_path / "a", {}) == [False, "1s", "5s", "1s", 1.0]
    user = {"DASK_DISTRIBUTED__WORKER__PROFILE__ENABLED": "True", "DASK_DISTRIBUTED__ADMIN__TICK__INTERVAL": "50ms",
            "DASK_DISTRIBUTED__SCHEDULER__WORKER_SATURATION": "1.1"}
    assert _worker_config(tmp_path / "b", user) == [True, "50ms", "5s", "1s", 1.1]
