"""Webhooks at the edge: a callback the server must not call is a 422 at spec.job.webhook.url.

Real app (TestClient), real SQLite store, real embedded broker; the receiving side and the
retries are in tests/worker/test_webhooks.py.
"""

from __future__ import annotations

from typing import Any

import pytest
from api_support import AUTH

from app.webhooks import host_allowed

SECRETS = ["default:default-team-secret-0123", "red:red-team-secret-456789"]
ALLOWED = {
    "webhook_allowed_hosts": ["127.0.0.1", "localhost", "*.hooks.example.org"],
    "webhook_secrets": SECRETS,
}


def post(client: Any, ce5: dict[str, Any], webhook: Any, headers: dict[str, str] = AUTH) -> Any:
    return client.post("/api/v1/jobs", json={"kind": "simulate", "spec": {**ce5, "job": {"webhook": webhook}}},
                       headers=headers)  # fmt: skip


def only_problem(res: Any) -> dict[str, Any]:
    assert res.status_code == 422, res.text
    (problem,) = res.json()["detail"]
    return dict(problem)


URL_LOC = ["body", "spec", "job", "webhook", "url"]


def test_a_host_not_on_the_allow_list_is_refused(make_client: Any, ce5: dict[str, Any]) -> None:
    client = make_client(**ALLOWED, webhook_allowed_networks=["127.0.0.1/32"])
    for url in ("http://169.254.169.254/latest/meta-data", "https://example.org/hook", "http://10.0.0.1/x"):
        problem = only_problem(post(client, ce5, {"url": url}))
        assert problem["loc"] == URL_LOC and "allow-list" in problem["msg"], problem
    res = post(client, ce5, {"url": "http://127.0.0.1:9/hook", "events": ["succeeded"]})
    assert res.status_code == 202, res.text
    job_id = res.json()["id"]
    assert client.get(f"/api/v1/jobs/{job_id}/deliveries").json() == {"job_id": job_id, "data": []}


def test_an_allowed_name_that_resolves_to_loopback_is_refused(make_client: Any, ce5: dict[str, Any]) -> None:
    # "localhost" is on the list, but it resolves to a loopback address, which is not allowed here.
    client = make_client(**ALLOWED)
    problem = only_problem(post(client, ce5, {"url": "http://localhost:8000/hook"}))
    assert problem["loc"] == URL_LOC and "not a public address" in problem["msg"], problem
    problem = only_problem(post(client, ce5, {"url": "http://127.0.0.1/hook"}))
    assert "127.0.0.1" in problem["msg"] and "not a public address" in problem["msg"], problem


def test_no_webhooks_without_an_allow_list_or_a_team_secret(make_client: Any, ce5: dict[str, Any]) -> None:
    closed = make_client(webhook_secrets=SECRETS)
    problem = only_problem(post(closed, ce5, {"url": "https://hooks.example.org/x"}))
    assert problem["loc"] == URL_LOC and "accepts no webhooks" in problem["msg"]
    blue = {"Authorization": "Bearer blue-key-456"}
    client = make_client(**ALLOWED, webhook_allowed_networks=["127.0.0.1/32"], api_keys=["blue:blue-key-456"])
    problem = only_problem(post(client, ce5, {"url": "http://127.0.0.1/hook"}, blue))
    assert problem["loc"] == URL_LOC and "no webhook secret" in problem["msg"] and "blue" in problem["msg"]


@pytest.mark.parametrize(
    ("webhook", "loc", "words"),
    [
        ({"url": "ftp://127.0.0.1/x"}, URL_LOC, "pattern"),
        ({"url": "http://user:pw@127.0.0.1/x"}, URL_LOC, "credentials"),
        ({"url": "http://127.0.0.1/x", "events": ["done"]}, [*URL_LOC[:-1], "events", 0], "started"),
        ({"url": "http://127.0.0.1/x", "events": ["failed", "failed"]}, [*URL_LOC[:-1], "events", 1], "twice"),
        ({"url": "http://127.0.0.1/x", "secret": "x"}, [*URL_LOC[:-1], "secret"], "xtra"),
        ({"url": "http://127.0.0.1/" + "a" * 2000}, URL_LOC, "2000"),
    ],
)
def test_bad_webhook_objects_name_their_field(
    make_client: Any, ce5: dict[str, Any], webhook: dict[str, Any], loc: list[Any], words: str
) -> None:
    client = make_client(**ALLOWED, webhook_allowed_networks=["127.0.0.1/32"])
    res = post(client, ce5, webhook)
    assert res.status_code == 422, res.text
    problems = res.json()["detail"]
    assert any(p["loc"] == loc and words in p["msg"] for p in problems), problems


def test_allow_list_patterns() -> None:
    allowed = ["hooks.example.org", "*.ops.example.net"]
    assert host_allowed("HOOKS.example.org.", allowed)
    assert host_allowed("a.ops.example.net", allowed) and host_allowed("b.a.ops.example.net", allowed)
    assert not host_allowed("ops.example.net", allowed)  # the wildcard names subdomains only
    assert not host_allowed("evilops.example.net", allowed) and not host_allowed("hooks.example.org.evil", allowed)
