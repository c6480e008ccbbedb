"""Settings: defaults, RAYDUFF_* environment variables, flags over both; the serve flags."""

from __future__ import annotations

import pytest

from rayduff.cli import build_parser
from service.config import Settings


def test_defaults_env_and_flags():
    s = Settings.from_env({})
    assert s.data_dir == "./rayduff-data" and s.workers == 2 and s.scheduler is None and s.host == "127.0.0.1"
    env = {"RAYDUFF_DATA_DIR": "/tmp/x", "RAYDUFF_MAX_POINTS": "7", "RAYDUFF_SCHEDULER": "tcp://h:8786",
           "RAYDUFF_MAX_QUEUED_JOBS": "3", "RAYDUFF_MAX_REQUEST_BYTES": "1000"}
    s = Settings.from_env(env)
    assert (s.data_dir, s.max_points, s.scheduler, s.max_queued_jobs, s.max_request_bytes) == ("/tmp/x", 7, "tcp://h:8786", 3, 1000)
    assert s.stores == "/tmp/x/jobs" and str(s.ledger_path) == "/tmp/x/ledger.sqlite"
    s = Settings.from_env(env, max_points=9, data_dir=None)
    assert s.max_points == 9 and s.data_dir == "/tmp/x"
    assert Settings.from_env({"RAYDUFF_STORE_ROOT": "s3://bucket/prefix"}).stores == "s3://bucket/prefix"
    with pytest.raises(ValueError, match="RAYDUFF_WORKERS"):
        Settings.from_env({"RAYDUFF_WORKERS": "two"})
    with pytest.raises(ValueError, match="workers"):
        Settings.from_env({}, workers=0)


def test_serve_flags_cover_every_setting():
    args = build_parser().parse_args(["serve", "--port", "9000", "--scheduler", "tcp://127.0.0.1:8786",
                                      "--data-dir", "/d", "--workers", "3", "--max-points", "10"])
    assert (args.port, args.scheduler, args.data_dir, args.workers, args.max_points) == (9000, "tcp://127.0.0.1:8786", "/d", 3, 10)
    for name in Settings.describe():
        assert hasattr(args, name)
    assert args.max_queued_jobs is None  # not given: the environment or the default decides
