"""The map's two numbers in Debian's chromium: first ring on screen after the result is ready, and
the time of one altitude-slider step. Prints one JSON object.

    python bench/web_map.py                                   # faces: 10 rings, 19 levels, 2,000 MC points each
    python bench/web_map.py --method moead                    # the paper's: 10 rings x 360 vertices, blended
    python bench/web_map.py --method moead --altitudes 40 --vertices 720 --points 5000 --steps 500 --runs 5
    python bench/web_map.py --geojson /tmp/faces_out/tube.geojson   # a real result (`tubes tube ce5 --out ...`)
    python bench/web_map.py --viewport 390x844                # a phone
    python bench/web_map.py --trace                           # also: the steps' CPU time and GCs

Two slider paths, as the page has them (web/js/slider.js). `--method faces` (the tube's default
method) makes a synthetic faces tube (tests/web/web_synthetic.py `faces_tube`): a ring per altitude
1 km apart whose shape changes with altitude (a disc, an annulus, two parts one with a hole, two
parts), each circle of `--vertices` vertices, and `ring_level` features 500 m apart; the slider then
shows the engine's level, and a step walks to another level every time (a stride coprime with the
number of levels), so every step redraws. `--method moead` is the paper's tube (`synthetic_tube`:
every ring on one angular grid), the slider blending two rings each step, timed as before.
`--geojson FILE` benches a stored result instead; its slider path is whichever the page picks.

It starts the API (uvicorn of app.api.main:create_app, SQLite store in a temporary directory, no
worker: the result is written through the real JobStore), opens the page on a job that is still
running, marks the job succeeded with a synthetic tube of the given size (tests/web/web_synthetic.py,
the engine's GeoJSON shape), and reads the page's performance.now() stamps. "ready_to_first_ring_s"
runs from the store's commit to the first frame with the rings (wall clock, one machine); it
includes the page's poll interval (250 ms) and the server's status cache (0.25 s). A slider step
is the input handler plus the style and layout it forces, wall clock (performance.now()).

The steps start as soon as the Monte Carlo cloud is drawn, with no warm-up: the first steps are
what a user dragging the slider at once meets, the JIT still cold and the result's own garbage (the
parsed GeoJSON, 20,000 cloud markers) not yet collected. Every step counts: median, p95, p99, max
and the number over the 16 ms target, nothing dropped. On a busy machine a step's wall time also
holds the time the OS ran something else; --trace repeats the steps under a chromium trace (which
slows them, so its own wall times are not the benchmark) and reports each step's CPU time on the
page's main thread and the garbage collections during the steps, to tell the page's work from the
machine's load.
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import statistics
import subprocess
import sys
import tempfile
import time
import urllib.request
import uuid
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(REPO), str(REPO / "tests" / "web")]

from web_support import CHROMIUM_ARGS, PageRecord, block_network  # noqa: E402
from web_synthetic import faces_tube, synthetic_tube  # noqa: E402

from app.store import JobStore  # noqa: E402

# The blend path (moead): 200 positions, walked in a scrambled order.
STEPS_JS = """async (n) => {
  const s = document.getElementById('altitude-slider'), lo = Number(s.min), hi = Number(s.max);
  const path = document.querySelector('path.tube-slider-ring'), out = [];
  for (let i = 0; i < n; i++) {
    const t0 = performance.now();
    s.value = String(lo + (hi - lo) * ((i * 37) % n) / n);
    s.dispatchEvent(new Event('input'));
    path.getBoundingClientRect();
    out.push(performance.now() - t0);
    if (i % 20 === 0) await new Promise(r => requestAnimationFrame(r));
  }
  return out;
}"""


# The level path (faces): the slider's positions are the levels; each step goes to another level.
LEVEL_STEPS_JS = """async (n) => {
  const s = document.getElementById('altitude-slider'), lo = Number(s.min), step = Number(s.step);
  const k = Math.round((Number(s.max) - lo) / step) + 1, out = [];
  const path = document.querySelector('path.tube-slider-ring');
  const gcd = (a, b) => b ? gcd(b, a % b) : a;
  let stride = Math.max(1, Math.floor(k / 2.6));
  while (gcd(stride, k) !== 1) stride++;
  for (let i = 0; i < n; i++) {
    const t0 = performance.now();
    s.value = String(lo + step * ((i * stride) % k));
    s.dispatchEvent(new Event('input'));
    path.getBoundingClientRect();
    out.push(performance.now() - t0);
    if (i % 20 === 0) await new Promise(r => requestAnimationFrame(r));
  }
  return out;
}"""


def free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


def quantile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(q * len(ordered)))]


def summary(values: list[float]) -> dict[str, Any]:
    return {
        "median": statistics.median(values),
        "p95": quantile(values, 0.95),
        "p99": quantile(values, 0.99),
        "max": max(values),
        "over_16ms": sum(1 for v in values if v > 16.0),
        "steps": len(values),
    }


def traced_steps(browser: Any, pg: Any, steps: int, path: Path, steps_js: str) -> dict[str, Any]:
    """The steps again under a chromium trace: each step's CPU time on the main thread, and the GCs."""
    browser.start_tracing(page=pg, path=str(path), categories=["devtools.timeline", "v8"])
    pg.evaluate(steps_js, steps)
    browser.stop_tracing()
    events = json.loads(path.read_text())["traceEvents"]
    main = {
        (e["pid"], e["tid"])
        for e in events
        if e.get("ph") == "M" and e.get("name") == "thread_name" and e["args"].get("name") == "CrRendererMain"
    }
    on_main = [e for e in events if e.get("ph") == "X" and (e.get("pid"), e.get("tid")) in main]
    inputs = sorted(
        (
            e
            for e in on_main
            if e["name"] == "EventDispatch" and e.get("args", {}).get("data", {}).get("type") == "input"
        ),
        key=lambda e: e["ts"],
    )
    # A step is its input event plus the style and layout that getBoundingClientRect() then forces
    # (the first of each after the event: the frames drawn every 20 steps are not steps).
    forced = sorted((e for e in on_main if e["name"] in ("UpdateLayoutTree", "Layout")), key=lambda e: e["ts"])
    cpu, wall = [], []
    for k, e in enumerate(inputs):
        end = e["ts"] + e["dur"]
        upto = inputs[k + 1]["ts"] if k + 1 < len(inputs) else float("inf")
        after = [f for f in forced if end <= f["ts"] < upto]
        style = next((f for f in after if f["name"] == "UpdateLayoutTree"), None)
        layout = next((f for f in after if f["name"] == "Layout"), None)
        parts = [e] + [f for f in (style, layout) if f is not None]
        cpu.append(sum(f.get("tdur", f["dur"]) for f in parts) / 1000)
        wall.append((max(f["ts"] + f["dur"] for f in parts) - e["ts"]) / 1000)
    first, last = inputs[0]["ts"], inputs[-1]["ts"] + inputs[-1]["dur"]
    gcs = [e for e in on_main if e["name"] in ("MinorGC", "MajorGC") and first <= e["ts"] <= last]
    return {
        "step_cpu_ms": summary(cpu),
        "step_wall_ms": summary(wall),
        "gcs": [{"kind": e["name"], "wall_ms": e["dur"] / 1000, "cpu_ms": e.get("tdur", 0) / 1000} for e in gcs],
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--method", choices=("faces", "moead"), default="faces", help="which tube's shape (default faces)")
    ap.add_argument("--geojson", type=Path, help="bench this stored result (a tube.geojson) instead of a synthetic one")
    ap.add_argument("--altitudes", type=int, default=10, help="rings in the tube")
    ap.add_argument("--vertices", type=int, default=360, help="vertices per ring (faces: per boundary circle)")
    ap.add_argument("--points", type=int, default=2000, help="Monte Carlo points per altitude")
    ap.add_argument("--steps", type=int, default=200, help="slider steps to time")
    ap.add_argument("--runs", type=int, default=3, help="first-ring measurements")
    ap.add_argument("--viewport", default="1440x900", help="window size, WxH")
    ap.add_argument("--trace", action="store_true", help="repeat the steps under a chromium trace")
    ap.add_argument("--chromium", default="/usr/bin/chromium")
    args = ap.parse_args()

    from playwright.sync_api import sync_playwright

    width, height = (int(v) for v in args.viewport.split("x"))
    top = 1000.0 * (args.altitudes + 1)
    altitudes = tuple(top - 1000.0 * (i + 1) for i in range(args.altitudes))
    if args.geojson:
        tube = json.loads(args.geojson.read_text())
    elif args.method == "faces":
        tube = faces_tube(altitudes_m=altitudes, n_vertices=args.vertices, n_mc=args.points)
    else:
        tube = synthetic_tube(altitudes_m=altitudes, n_vertices=args.vertices, n_mc=args.points)
    kinds = [(f.get("properties") or {}).get("kind") for f in tube["features"]]
    levels = kinds.count("ring_level")
    steps_js = LEVEL_STEPS_JS if levels >= 2 else STEPS_JS
    with tempfile.TemporaryDirectory() as tmp:
        store_url = f"sqlite:///{tmp}/tubes.sqlite"
        port = free_port()
        env = {
            **os.environ,
            "DATABASE_URL": store_url,
            "TUBES_DATA_DIR": tmp,
            "TUBES_API_KEYS": "bench",
            "TUBES_TILE_URL": "",
            "TUBES_SWEEP_INTERVAL_S": "0",
            "TUBES_EMBEDDED_WORKER": "false",
        }
        env.pop("REDIS_URL", None)
        server = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "uvicorn",
                "--factory",
                "app.api.main:create_app",
                "--host",
                "127.0.0.1",
                "--port",
                str(port),
                "--log-level",
                "warning",
            ],
            cwd=REPO,
            env=env,
        )
        url = f"http://127.0.0.1:{port}"
        try:
            for _ in range(300):
                try:
                    urllib.request.urlopen(url + "/api/v1/config", timeout=1)
                    break
                except OSError:
                    time.sleep(0.2)
            store = JobStore(store_url)
            store.create_schema()
            firsts: list[dict[str, Any]] = []
            with sync_playwright() as pw:
                browser = pw.chromium.launch(executable_path=args.chromium, args=CHROMIUM_ARGS)
                phone = width < 700
                context = browser.new_context(
                    viewport={"width": width, "height": height},
                    **({"has_touch": True, "is_mobile": True, "device_scale_factor": 2} if phone else {}),
                )
                block_network(context, PageRecord())
                pg = context.new_page()
                for _run in range(args.runs):
                    job_id = str(uuid.uuid4())  # the API answers 404 for ids that are not UUIDs
                    store.create_job(job_id, "tube", {"name": "ce5"})
                    store.claim(job_id, "bench", stale_after_s=3600, max_attempts=3)
                    pg.goto("about:blank")
                    pg.goto(f"{url}/#job={job_id}")
                    pg.wait_for_function("window.TubesApp && TubesApp.state.pendingOpen !== null", timeout=30_000)
                    pg.wait_for_timeout(300)
                    ready = time.time()
                    store.succeed(job_id, tube)
                    pg.wait_for_selector("path.tube-ring", timeout=30_000)
                    t = pg.evaluate("TubesApp.state.timings")
                    firsts.append(
                        {
                            "ready_to_first_ring_s": t["firstRingEpochMs"] / 1000 - ready,
                            "seen_to_first_ring_ms": t["firstRing"] - t["resultSeen"],
                            "draw_ms": t["drawMs"],
                        }
                    )
                pg.wait_for_selector("body[data-cloud='1']", timeout=30_000)
                slider_on = pg.evaluate("!document.getElementById('altitude-slider').disabled")
                steps = pg.evaluate(steps_js, args.steps) if slider_on else []
                info = pg.inner_text("#slider-info")
                traced = None
                if args.trace and steps:
                    traced = traced_steps(browser, pg, args.steps, Path(tmp) / "trace.json", steps_js)
                browser.close()
            store.dispose()
        finally:
            server.terminate()
            try:
                server.wait(timeout=30)  # a busy machine has taken longer than 10 s to shut it down
            except subprocess.TimeoutExpired:
                server.kill()
                server.wait(timeout=10)
    first = [f["ready_to_first_ring_s"] for f in firsts]
    print(
        json.dumps(
            {
                "benchmark": "web_map",
                "viewport": args.viewport,
                "method": "geojson " + str(args.geojson) if args.geojson else args.method,
                "rings": kinds.count("ring"),
                "ring_levels": levels,
                "slider_path": "levels" if levels >= 2 else "blend",
                "vertices": args.vertices if not args.geojson else None,
                "points_per_altitude": args.points if not args.geojson else None,
                "result_bytes": len(json.dumps(tube)),
                "first_ring_s": {"median": statistics.median(first), "max": max(first), "runs": firsts},
                "slider_step_ms": summary(steps) if steps else None,
                "slider_info_last": info,
                **({"slider_step_traced": traced} if traced else {}),
            },
            indent=1,
        )
    )


if __name__ == "__main__":
    main()
