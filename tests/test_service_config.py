"""Settings: defaults, RAYDUFF_* environment variables, flags over both; the serve flags."""

from __future__ import annotations

import pytest

from rayduff.cli import build_parser
from service.config import Settings, SettingsError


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


@pytest.mark.parametrize("env, overrides, line", [
    # an integer that is no integer: named by the variable whose text it is
    ({"RAYDUFF_PORT": "80.5"}, {}, "RAYDUFF_PORT: must be an integer, got '80.5'"),
    ({}, {"max_points": "many"}, "max_points: must be an integer, got 'many'"),
    # integer ranges: named by the setting, with the range
    ({"RAYDUFF_WORKER_NICE": "20"}, {}, "worker_nice: must be in 0..19"),
    ({}, {"chunk_retries": -1}, "chunk_retries: must be >= 0"),
    # a secret: the rule, never the value
    ({"RAYDUFF_TOKEN": "tiny"}, {}, "token: must be at least 8 characters, without spaces"),
    ({"RAYDUFF_STORAGE_OPTIONS": '["secret-key"]'}, {}, "storage_options: must be a JSON object"),
    # every bad setting, each once, on one line
    ({"RAYDUFF_WORKERS": "0", "RAYDUFF_PORT": "x"}, {"token": "a b c d e f"},
     "RAYDUFF_PORT: must be an integer, got 'x'; workers: must be >= 1; token: must be at least 8 characters, "
     "without spaces"),
])
def test_a_bad_setting_names_itself_and_the_reason(env, overrides, line):
    with pytest.raises(SettingsError) as refused:
        Settings.from_env(env, **overrides)
    assert str(refused.value) == line
    assert "secret-key" not in str(refused.value) and "tiny" not in str(refused.value)


def test_secrets_stay_out_of_repr_and_flags_are_typed():
    s = Settings.from_env({"RAYDUFF_STORAGE_OPTIONS": '{"key": "AKIA-secret"}', "RAYDUFF_TOKEN": "t0ken-value"})
    assert "AKIA" not in repr(s) and "t0ken" not in repr(s)
    assert s.storage_options_dict == {"key": "AKIA-secret"} and s.token.get_secret_value() == "t0ken-value"
    described = Settings.describe()
    assert described["port"]["type"] is int and described["token"]["type"] is str
    assert described["worker_nice"]["env"] == "RAYDUFF_WORKER_NICE" and described["workers"]["default"] == 2
    with pytest.raises(TypeError, match="unknown settings: bogus"):
        Settings.from_env({}, bogus=1)
