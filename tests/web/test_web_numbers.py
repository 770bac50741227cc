"""The issue's two numbers measured in chromium: the first ring on screen after the result is ready,
and a slider step on a 10-altitude tube.

The targets (1 s, 16 ms) are benchmark figures: bench/web_map.py measures them on a quiet machine
for BENCHMARKS.md. A test is not a benchmark, so these only check that the page draws in time to be
usable at all on a loaded CI machine (bounds several times the targets) and record what they saw in
artifacts/web/numbers-*.json.
"""

from __future__ import annotations

import json
import statistics
import time
import uuid
from typing import Any

import pytest
from web_support import ARTIFACTS, LiveServer, PageRecord, SeededJobs
from web_synthetic import synthetic_tube

pytestmark = pytest.mark.timeout(120)

# What one slider step costs in the page: the input handler (interpolate 360 vertices, set the SVG
# path) plus the style and layout the browser must then do before it can paint (forced here).
SLIDER_STEPS_JS = """async (n) => {
  const slider = document.getElementById('altitude-slider'), lo = Number(slider.min), hi = Number(slider.max);
  const path = document.querySelector('path.tube-slider-ring');
  const times = [];
  for (let i = 0; i < n; i++) {
    const t0 = performance.now();
    slider.value = String(lo + (hi - lo) * ((i * 37) % n) / n);
    slider.dispatchEvent(new Event('input'));
    path.getBoundingClientRect();
    times.push(performance.now() - t0);
    if (i % 20 === 0) await new Promise(r => requestAnimationFrame(r));
  }
  return times;
}"""


def record(name: str, data: dict[str, Any]) -> None:
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    (ARTIFACTS / f"numbers-{name}.json").write_text(json.dumps(data, indent=1))


@pytest.mark.parametrize("size", ["test-tube", "ten-altitudes-20k-points"])
def test_first_ring_on_screen_soon_after_the_result(
    page: tuple[Any, PageRecord], live_server: LiveServer, seeded: SeededJobs, size: str
) -> None:
    from app.store import JobStore

    pg, _ = page
    # The service's small test tube, and one the size of a paper-settings result: 10 rings of 360
    # vertices and 2,000 Monte Carlo points per altitude (a 1 MB GeoJSON).
    result = (
        seeded.result
        if size == "test-tube"
        else synthetic_tube(altitudes_m=tuple(float(a) for a in range(10_000, 0, -1000)), n_vertices=360, n_mc=2000)
    )
    store = JobStore(live_server.store_url)
    samples = []
    try:
        for _ in range(3):
            job_id = "web-first-ring-" + uuid.uuid4().hex[:8]
            store.create_job(job_id, "tube", {"name": "ce5"})
            store.claim(job_id, "web-tests", stale_after_s=3600, max_attempts=3)
            store.report_progress(job_id, 0.9, "assembly")
            pg.goto("about:blank")
            pg.goto(f"{live_server.url}/#job={job_id}")
            pg.wait_for_function("TubesApp.state.pendingOpen !== null")
            pg.wait_for_timeout(300)
            ready = time.time()
            assert store.succeed(job_id, result)  # the result is ready now
            pg.wait_for_selector("path.tube-ring", timeout=5000)
            t = pg.evaluate("TubesApp.state.timings")
            samples.append(
                {
                    "ready_to_first_ring_s": t["firstRingEpochMs"] / 1000 - ready,
                    "seen_to_first_ring_ms": t["firstRing"] - t["resultSeen"],
                    "draw_ms": t["drawMs"],
                }
            )
    finally:
        store.dispose()
    worst = max(s["ready_to_first_ring_s"] for s in samples)
    n_rings = sum(1 for f in result["features"] if f["properties"].get("kind") == "ring")
    n_points = sum(
        len(f["geometry"]["coordinates"]) for f in result["features"] if f["properties"].get("kind") == "montecarlo"
    )
    record(
        f"first-ring-{size}",
        {
            "samples": samples,
            "worst_s": worst,
            "n_rings": n_rings,
            "mc_points": n_points,
            "result_bytes": len(json.dumps(result)),
        },
    )
    # The target is 1 s (bench/web_map.py); 5 s here means the draw is not waiting on anything.
    assert worst < 5.0, samples


@pytest.mark.parametrize("viewport", ["desktop", "phone"])
def test_slider_step_redraws_quickly_on_a_10_altitude_tube(
    browser: Any, live_server: LiveServer, viewport: str
) -> None:
    from web_support import DESKTOP, PHONE, block_network

    from app.store import JobStore

    tube = synthetic_tube(altitudes_m=tuple(float(a) for a in range(10_000, 0, -1000)), n_vertices=360, n_mc=2000)
    store = JobStore(live_server.store_url)
    job_id = "web-slider-" + uuid.uuid4().hex[:8]
    store.create_job(job_id, "tube", {"name": "ce5"})
    store.claim(job_id, "web-tests", stale_after_s=3600, max_attempts=3)
    assert store.succeed(job_id, tube)
    store.dispose()
    options: dict[str, Any] = (
        {"has_touch": True, "is_mobile": True, "device_scale_factor": 2} if viewport == "phone" else {}
    )
    context = browser.new_context(viewport=DESKTOP if viewport == "desktop" else PHONE, **options)
    block_network(context, PageRecord())
    pg = context.new_page()
    try:
        pg.goto(f"{live_server.url}/#job={job_id}")
        pg.wait_for_selector("path.tube-slider-ring")
        pg.wait_for_selector("body[data-cloud='1']")
        assert pg.locator("path.tube-ring").count() == 10
        times = pg.evaluate(SLIDER_STEPS_JS, 200)
    finally:
        context.close()
    times.sort()
    median, p95 = statistics.median(times), times[int(0.95 * len(times))]
    record(
        f"slider-{viewport}",
        {
            "steps": len(times),
            "median_ms": median,
            "p95_ms": p95,
            "max_ms": times[-1],
            "altitudes": 10,
            "vertices": 360,
        },
    )
    # The target is a 16 ms step (bench/web_map.py); these bounds catch a redraw that does real work
    # per step (re-projecting every layer, say) without failing on a loaded machine's tail.
    assert median < 50.0, (median, p95, times[-1])
    assert p95 < 250.0, (median, p95, times[-1])
