"""Parse once at the edge: a tube job's case is validated once by the API and once by each worker task.

The real API (FastAPI app, embedded SQLite broker, SQLite store) takes the POST; the real task bodies
(``worker.execution``) then plan, solve every part and assemble in this process, in the order a
worker pool would, so that the Case validations of each step can be counted. The count is taken at
the Case's whole-case validator, which runs once per validation of a Case (or a Spec).
"""

from __future__ import annotations

from collections import Counter
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient

import app.spec.case as spec_case
from app.config import get_settings
from app.jobs import make_celery
from app.preflight import ResolvedJob
from app.store import JobStore
from worker.context import WorkerContext
from worker.execution import execute_assembly, execute_job, execute_part

KEY = "resolved-job-test-key"


def test_a_tube_job_validates_its_case_once_in_the_api_and_once_per_task(
    tmp_path: Path, ce5: dict[str, Any], monkeypatch: pytest.MonkeyPatch
) -> None:
    from app.api.main import create_app

    validations: Counter[str] = Counter()
    phase = "api"
    real = spec_case.case_problems

    def counted(case: Any) -> Any:
        validations[phase] += 1
        return real(case)

    monkeypatch.setattr(spec_case, "case_problems", counted)
    settings = get_settings(
        data_dir=tmp_path / "var", database_url=f"sqlite:///{tmp_path / 'tubes.sqlite'}", redis_url=None,
        api_keys=[KEY], sweep_interval_s=0, embedded_worker=False, tube_parts=3,
    )  # fmt: skip
    job = {"altitudes_m": [3000], "population": 10, "generations": 1, "n": 0, "seed": 5}
    with TestClient(create_app(settings)) as client:
        res = client.post(
            "/api/v1/jobs",
            json={"kind": "tube", "spec": {**ce5, "job": job}},
            headers={"Authorization": f"Bearer {KEY}"},
        )
        assert res.status_code == 202, res.text
    job_id = res.json()["id"]
    assert validations == {"api": 1}

    store = JobStore(settings.store_url)
    ctx = WorkerContext(settings, store)
    celery = make_celery(settings)
    stored = ResolvedJob.from_stored(store.get_spec(job_id))  # what the API stored: the resolution
    validations.clear()

    phase = "plan"
    assert execute_job(ctx, celery, job_id, "test-worker").startswith("fanned out")
    parts = store.parts_not_done(job_id)
    # No worker has said it is alive here: one part per process of this host's pool (TUBES_TUBE_PARTS).
    assert stored.settings.n_subproblems == 8 and len(parts) == settings.tube_parts == 3
    for idx in parts:
        phase = f"part {idx}"
        assert execute_part(ctx, celery, job_id, idx, False, "test-worker") == idx
    phase = "assembly"
    assert execute_assembly(ctx, job_id) == "succeeded"
    assert validations == {"plan": 1, "assembly": 1, **{f"part {i}": 1 for i in parts}}

    record = store.get_job(job_id)
    assert record is not None and record.status == "succeeded"
    assert record.summary is not None and record.summary["settings"] == stored.settings.to_dict()
    rings = [f for f in record.result["features"] if f["properties"]["kind"] == "ring"]
    assert [f["properties"]["altitude_m"] for f in rings] == [3000.0]
    store.dispose()
