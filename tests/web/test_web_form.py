"""The job form: the day's defaults, the cost before Submit, and every refusal shown where it belongs."""

from __future__ import annotations

import json
import uuid
from typing import Any

import httpx
import pytest
from web_support import API_KEY, LiveServer, PageRecord, SeededJobs, screenshot

pytestmark = pytest.mark.timeout(120)


def fresh(pg: Any, url: str) -> None:
    pg.goto(url + "/")
    pg.wait_for_selector("body[data-ready='1']")


def in_viewport(pg: Any, selector: str) -> bool:
    return bool(
        pg.eval_on_selector(
            selector, "e => { const r = e.getBoundingClientRect(); return r.bottom > 0 && r.top < window.innerHeight; }"
        )
    )


def field_error(pg: Any, selector: str) -> str:
    """The message shown next to a form field (in its label or table cell)."""
    return str(
        pg.eval_on_selector(
            selector,
            "e => { const n = (e.closest('label, td, fieldset') || e.parentNode).querySelector('.field-error');"
            " return n ? n.textContent : ''; }",
        )
    )


def test_defaults_are_the_paper_altitudes_down_to_the_ground(
    any_page: tuple[Any, PageRecord], live_server: LiveServer
) -> None:
    pg, record = any_page
    fresh(pg, live_server.url)
    case = httpx.get(f"{live_server.url}/api/v1/cases/ce5").json()
    ground = case["ground_altitude_m"]
    alts = [float(a) for a in pg.input_value("#job-altitudes").split(",")]
    assert min(alts) == ground, "the ground ring (the landing footprint) is asked for by default"
    lowest_deployment = case["deployment"]["altitude_m"] - next(
        u["half_width"] for u in case["uncertainty"] if u["name"] == "deployment_altitude_m"
    )
    assert all(ground <= a < lowest_deployment for a in alts)
    assert alts == sorted(alts, reverse=True)
    assert {9000.0, 7000.0, 5000.0, 3000.0} <= set(alts)
    # Job settings stay empty, so the server's default method and run size apply.
    for field in ("#job-budget", "#job-seed", "#job-n", "#job-population", "#job-generations"):
        assert pg.input_value(field) == "", field
    hint = pg.inner_text("#vary-hint")
    assert "every uncertain parameter" not in hint
    assert "paper's six" in hint
    screenshot(pg, f"form-defaults-{pg.viewport_size['width']}.png")
    assert record.blocked == []


def test_estimate_line_follows_the_server(page: tuple[Any, PageRecord], live_server: LiveServer) -> None:
    """Shown with the server's figures when POST /jobs/estimate exists; hidden while it does not."""
    pg, _ = page
    with pg.expect_response(lambda r: r.url.endswith("/api/v1/jobs/estimate"), timeout=10_000) as info:
        fresh(pg, live_server.url)
    response = info.value
    body = response.request.post_data_json
    assert body["kind"] == "tube" and body["spec"]["name"] == "ce5", "the form's own body is estimated"
    if response.status in (404, 405):
        pg.fill("#job-budget", "3000")
        pg.wait_for_timeout(600)
        assert pg.is_hidden("#estimate"), "no cost line from a server that cannot estimate"
        return
    assert response.status == 200, response.text()
    with pg.expect_response(lambda r: r.url.endswith("/api/v1/jobs/estimate"), timeout=5000) as info:
        pg.fill("#job-budget", "30000")
    assert info.value.request.post_data_json["spec"]["job"]["budget"] == 30000
    data = info.value.json()
    pg.wait_for_function(
        "s => document.getElementById('estimate').textContent.includes(s)", arg=f"{data['simulations']:,}"
    )
    assert pg.is_visible("#estimate")
    assert f"{data['simulations']:,}" in pg.inner_text("#job-defaults")


def test_every_problem_of_a_422_is_shown_at_its_field_and_at_the_button(
    any_page: tuple[Any, PageRecord], live_server: LiveServer
) -> None:
    pg, record = any_page
    fresh(pg, live_server.url)
    pg.fill("#api-key", API_KEY)
    # Two problems the page cannot see but the server's schema does, and one in a field the form
    # does not show (the loaded case is edited as a bad case file would be).
    directions = pg.input_value("#wind-direction").split(",")
    directions[1] = " 720"
    pg.fill("#wind-direction", ",".join(directions))
    pg.evaluate("TubesApp.state.spec.capsule.mass_kg = -5")
    with pg.expect_response(lambda r: r.url.endswith("/api/v1/jobs") and r.request.method == "POST") as info:
        pg.click("#submit-job")
    response = info.value
    assert response.status == 422
    detail = response.json()["detail"]
    assert len(detail) >= 2, detail
    pg.wait_for_selector("#submit-problems li")
    items = pg.eval_on_selector_all("#submit-problems li", "ls => ls.map(l => l.dataset.path)")
    assert "spec.wind.direction_from_deg[1]" in items
    assert "spec.capsule.mass_kg" in items
    assert len(items) == len(detail), "every problem at once"
    assert "invalid" in (pg.get_attribute("#wind-direction", "class") or "")
    assert "360" in field_error(pg, "#wind-direction")
    assert "not a field of this form" in pg.inner_text("#submit-problems li[data-path='spec.capsule.mass_kg']")
    assert in_viewport(pg, "#submit-problems")
    screenshot(pg, f"form-422-{pg.viewport_size['width']}.png")
    # "show" takes the user to the field.
    pg.click("#submit-problems li[data-path='spec.wind.direction_from_deg[1]'] button")
    assert in_viewport(pg, "#wind-direction")
    assert pg.evaluate("document.activeElement.id") == "wind-direction"
    assert record.errors == []


def test_problems_the_page_sees_are_all_marked_before_sending(
    page: tuple[Any, PageRecord], live_server: LiveServer
) -> None:
    pg, record = page
    fresh(pg, live_server.url)
    pg.fill("#api-key", API_KEY)
    pg.fill("#wind-speed", "5, x, 7")
    pg.fill("#half-width-2", "-3")
    pg.fill("#job-population", "2.5")
    posts: list[str] = []
    pg.on("request", lambda r: posts.append(r.url) if r.method == "POST" and r.url.endswith("/api/v1/jobs") else None)
    pg.click("#submit-job")
    pg.wait_for_selector("#submit-problems li")
    paths = pg.eval_on_selector_all("#submit-problems li", "ls => ls.map(l => l.dataset.path)")
    assert set(paths) == {"spec.wind.speed_mps", "spec.uncertainty[2].half_width", "spec.job.population"}
    for field in ("#wind-speed", "#half-width-2", "#job-population"):
        assert "invalid" in (pg.get_attribute(field, "class") or ""), field
        assert field_error(pg, field), field
    assert posts == [], "nothing is sent while the page itself sees a problem"
    assert record.errors == []


def test_a_body_over_the_limit_is_a_413_at_the_button(page: tuple[Any, PageRecord], live_server: LiveServer) -> None:
    pg, _ = page
    fresh(pg, live_server.url)
    pg.fill("#api-key", API_KEY)
    n = 130_000  # three lists of 130,000 numbers: well over the 1 MiB body limit
    pg.evaluate(
        """n => {
          const alts = Array.from({length: n}, (_, i) => 1000 + i / 10).join(", ");
          const same = v => Array.from({length: n}, () => v).join(", ");
          document.getElementById('wind-altitudes').value = alts;
          document.getElementById('wind-speed').value = same(5);
          document.getElementById('wind-direction').value = same(270);
        }""",
        n,
    )
    with pg.expect_response(lambda r: r.url.endswith("/api/v1/jobs") and r.request.method == "POST") as info:
        pg.click("#submit-job")
    assert info.value.status == 413
    pg.wait_for_selector("#submit-problems:has-text('HTTP 413')")
    assert in_viewport(pg, "#submit-problems")


def test_a_queue_that_is_down_is_a_503_at_the_button(
    page: tuple[Any, PageRecord], brokerless_server: LiveServer
) -> None:
    pg, _ = page
    fresh(pg, brokerless_server.url)
    pg.fill("#api-key", API_KEY)
    with pg.expect_response(
        lambda r: r.url.endswith("/api/v1/jobs") and r.request.method == "POST", timeout=30_000
    ) as info:
        pg.click("#submit-job")
    assert info.value.status == 503, info.value.text()
    pg.wait_for_selector("#submit-problems:has-text('HTTP 503')", timeout=30_000)
    assert "unavailable" in pg.inner_text("#submit-problems")


def test_kind_selector_submits_that_kind(page: tuple[Any, PageRecord], live_server: LiveServer) -> None:
    pg, _ = page
    fresh(pg, live_server.url)
    pg.fill("#api-key", API_KEY)
    pg.select_option("#job-kind", "simulate")
    assert pg.inner_text("#submit-job") == "Submit simulate job"
    with pg.expect_response(lambda r: r.url.endswith("/api/v1/jobs") and r.request.method == "POST") as info:
        pg.click("#submit-job")
    assert info.value.status == 202, info.value.text()
    body = json.loads(info.value.request.post_data or "{}")
    assert body["kind"] == "simulate"
    job_id = info.value.json()["id"]
    # It was submitted from the page, so the page waits for it and opens it: the track appears.
    pg.wait_for_selector("path.tube-nominal", timeout=60_000)
    assert job_id[:8] in pg.inner_text("#result-title")


def test_cancel_from_the_job_list(page: tuple[Any, PageRecord], live_server: LiveServer, seeded: SeededJobs) -> None:
    from app.store import JobStore

    pg, _ = page
    store = JobStore(live_server.store_url)
    job_id = str(uuid.uuid4())  # job ids are UUIDs: anything else is a 404
    store.create_job(job_id, "tube", {"name": "ce5"}, budget=20_000)
    store.claim(job_id, "web-tests", stale_after_s=3600, max_attempts=3)
    store.report_progress(job_id, 0.3, "subproblems")
    try:
        fresh(pg, live_server.url)
        item = f"#job-list li[data-job-id='{job_id}']"
        pg.wait_for_selector(item)
        cost = pg.inner_text(f"{item} .job-cost")
        assert "/ 20,000 simulations" in cost
        assert "running" in cost
        first = pg.inner_text(f"{item} .job-cost")
        pg.wait_for_timeout(2100)
        assert pg.inner_text(f"{item} .job-cost") != first, "the elapsed time ticks between polls"
        # Without a key the page says so instead of sending a DELETE that must fail.
        pg.click(f"{item} .job-cancel")
        assert "API key" in pg.inner_text(f"{item} .job-error")
        pg.fill("#api-key", API_KEY)
        with pg.expect_response(lambda r: r.request.method == "DELETE") as info:
            pg.click(f"{item} .job-cancel")
        assert info.value.status == 200, info.value.text()
        pg.wait_for_selector(f"{item}[data-status='cancelled']")
        assert pg.is_hidden(f"{item} .job-cancel")
        record = store.get_job(job_id)
        assert record is not None and record.status == "cancelled"
    finally:
        store.dispose()


def test_eta_is_shown_when_the_status_carries_it(page: tuple[Any, PageRecord], live_server: LiveServer) -> None:
    """The service helper adds eta_s to the status; the list shows it, counting down between polls."""
    pg, _ = page
    fresh(pg, live_server.url)
    status = httpx.get(f"{live_server.url}/api/v1/jobs?limit=1").json()["data"]
    text = pg.evaluate(
        """job => { const j = Object.assign({}, job, {id: 'eta-probe', status: 'running', eta_s: 125,
                    simulations_used: null, budget: 9000, timings: Object.assign({}, job.timings, {run_s: 65})});
          TubesApp.state.jobs.set('eta-probe', j); TubesApp.state.polledAt.set('eta-probe', performance.now());
          TubesApp.renderJobs();
          return document.querySelector("#job-list li[data-job-id='eta-probe'] .job-cost").textContent; }""",
        status[0],
    )
    assert "ETA 2 min 05 s" in text
    assert "running 1 min 05 s" in text
    assert "? / 9,000 simulations" in text


def test_the_method_and_its_tolerance_go_in_the_job_and_a_mismatch_is_shown_at_the_field(
    page: tuple[Any, PageRecord], live_server: LiveServer
) -> None:
    """Empty: the server's default (faces), priced 'up to'. moead with a tolerance: the server's 422 at the field."""
    pg, record = page
    fresh(pg, live_server.url)
    pg.wait_for_function("document.getElementById('estimate').textContent.includes('simulations')")
    estimate = pg.inner_text("#estimate")
    assert "up to" in estimate, estimate  # a faces job's budget is a bound, not its cost
    pg.fill("#api-key", API_KEY)
    pg.select_option("#job-method", "moead")
    pg.fill("#job-tolerance", "5")
    with pg.expect_response(lambda r: r.url.endswith("/api/v1/jobs") and r.request.method == "POST") as info:
        pg.click("#submit-job")
    body = info.value.request.post_data_json
    assert body["spec"]["job"]["method"] == "moead" and body["spec"]["job"]["tolerance_m"] == 5
    assert info.value.status == 422
    pg.wait_for_selector("#submit-problems li[data-path='spec.job.tolerance_m']")
    assert "faces" in field_error(pg, "#job-tolerance")
    assert record.errors == []
