"""Property-based run of the OpenAPI document: no generated request makes the server answer 5xx.

Schemathesis' lazy pytest fixture loader does not work with this pytest (it writes ``node._nodeid``),
so each operation's strategy is driven by Hypothesis directly; the checks are schemathesis' own.
"""

from __future__ import annotations

from typing import Any

import pytest
import schemathesis
from api_support import AUTH
from hypothesis import HealthCheck, given, settings
from schemathesis import GenerationMode
from schemathesis.checks import not_a_server_error

OPERATIONS = [
    ("POST", "/api/v1/jobs"),
    ("GET", "/api/v1/jobs"),
    ("GET", "/api/v1/jobs/{job_id}"),
    ("GET", "/api/v1/jobs/{job_id}/result"),
    ("GET", "/api/v1/jobs/{job_id}/metrics"),
    ("GET", "/api/v1/jobs/{job_id}/deliveries"),
    ("DELETE", "/api/v1/jobs/{job_id}"),
    ("GET", "/api/v1/cases/ce5"),
    ("GET", "/api/v1/health"),
    ("GET", "/ogc/processes/{process_id}"),
    ("POST", "/ogc/processes/{process_id}/execution"),
    ("GET", "/ogc/jobs"),
    ("GET", "/ogc/jobs/{job_id}"),
    ("GET", "/ogc/jobs/{job_id}/results"),
    ("DELETE", "/ogc/jobs/{job_id}"),
]


@pytest.fixture()
def api_schema(make_client: Any) -> Any:
    # The client has run the app's lifespan (tables exist); schemathesis then calls the same app.
    client = make_client(max_budget=50_000)
    return schemathesis.openapi.from_asgi("/openapi.json", client.app)


def test_every_service_operation_is_covered(api_schema: Any) -> None:
    found = {(op.ok().method.upper(), op.ok().path) for op in api_schema.get_all_operations()}
    assert set(OPERATIONS) <= found


# Negative generation needs something to break: the health probe and the case take no input.
NOTHING_NEGATIVE = {
    ("GET", "/api/v1/health"),
    ("GET", "/api/v1/cases/ce5"),
    ("GET", "/api/v1/jobs/{job_id}"),
    ("GET", "/api/v1/jobs/{job_id}/metrics"),
    ("GET", "/api/v1/jobs/{job_id}/deliveries"),
    ("GET", "/ogc/processes/{process_id}"),
    ("GET", "/ogc/jobs/{job_id}"),
    ("GET", "/ogc/jobs/{job_id}/results"),
}
RUNS = [(m, p, GenerationMode.POSITIVE) for m, p in OPERATIONS] + [
    (m, p, GenerationMode.NEGATIVE)
    for m, p in OPERATIONS
    # Nothing to break where the only input is a path string: any id is a valid request (a non-UUID
    # is a 404, tests/api/test_faults.py), as is any process name.
    if (m, p) not in NOTHING_NEGATIVE
]


@pytest.mark.parametrize(("method", "path", "mode"), RUNS, ids=[f"{m} {p} {g.value}" for m, p, g in RUNS])
def test_no_server_errors(api_schema: Any, method: str, path: str, mode: GenerationMode) -> None:
    operation = api_schema[path][method]
    calls: list[int] = []

    @given(case=operation.as_strategy(generation_mode=mode))
    @settings(max_examples=30, deadline=None, suppress_health_check=list(HealthCheck), database=None)
    def run(case: Any) -> None:
        for headers in (AUTH, {}):  # with and without a key: both must be 4xx at worst
            response = case.call_and_validate(headers=headers, checks=[not_a_server_error])
            calls.append(response.status_code)

    run()
    assert calls and max(calls) < 500
