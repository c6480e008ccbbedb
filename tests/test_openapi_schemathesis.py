"""schemathesis against the service's own OpenAPI document, over HTTP on loopback: every
operation, a bounded number of generated requests each (15, derandomized); no 5xx, and every
response matches the documented status codes, content types, headers and schemas; schema-
invalid requests are refused.

The server is its own (1 worker, small limits), so the generated scans stay small and no
other test's jobs are touched."""

from __future__ import annotations

import pytest
import schemathesis
from hypothesis import HealthCheck, settings

from conftest import ServerProcess, starts

pytestmark = pytest.mark.timeout(300)


@pytest.fixture(scope="module")
@starts("live")
def fuzz_server(tmp_path_factory):
    server = ServerProcess(tmp_path_factory.mktemp("fuzz") / "data", workers=1,
                           args=["--max-points", "16", "--max-queued-jobs", "1000", "--max-result-bytes", "1000000"])
    server.start()
    try:
        yield server
    finally:
        server.stop()


@pytest.fixture(scope="module")
def api_schema(fuzz_server):
    return schemathesis.openapi.from_url(f"{fuzz_server.url}/openapi.json")


schema = schemathesis.pytest.from_fixture("api_schema")


@schema.parametrize()
@settings(max_examples=15, deadline=None, derandomize=True, database=None,
          suppress_health_check=list(HealthCheck))
def test_api_conforms_to_its_openapi(case, fuzz_server):
    # Every check but positive_data_acceptance: a request the schema allows may still be refused
    # with a 4xx problem naming the field, by rules across fields (a parameter both fixed and
    # scanned) or by this server's limits (points, result size), which JSON Schema cannot state.
    response = case.call_and_validate(base_url=fuzz_server.url, timeout=30,
                                      excluded_checks=[schemathesis.checks.positive_data_acceptance])
    assert response.status_code < 500, response.text
