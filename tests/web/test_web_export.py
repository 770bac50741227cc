"""The standalone map.html export (offline in chromium), its builder, and the page's settings."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import httpx
import pytest
from web_support import LiveServer, SeededJobs, screenshot
from web_synthetic import synthetic_tube

from app.mapexport import altitude_colour, build_map_html

pytestmark = pytest.mark.timeout(120)

LEAFLET_DIR = Path(__file__).resolve().parents[2] / "web" / "vendor" / "leaflet"
URL = re.compile(r"""(?:https?:)?//[\w.-]+\.[a-z]{2,}[^\s"'<>)]*""", re.I)


def urls_in(text: str) -> set[str]:
    return set(URL.findall(text))


# Links in comments, the SVG namespace and the attribution prefix of Leaflet itself: never fetched.
LEAFLET_OWN_URLS = urls_in((LEAFLET_DIR / "leaflet.js").read_text(encoding="utf-8")) | urls_in(
    (LEAFLET_DIR / "leaflet.css").read_text(encoding="utf-8")
)

EXTERNAL_ASSET = re.compile(r"""<(?:script|link|img)\b[^>]*\b(?:src|href)\s*=\s*["']?(?:https?:)?//""", re.I)


def ring_colours(result: dict[str, Any]) -> dict[float, str]:
    alts = [f["properties"]["altitude_m"] for f in result["features"] if f["properties"].get("kind") == "ring"]
    return {a: altitude_colour(a, min(alts), max(alts)) for a in alts}


def test_map_html_opens_offline_and_draws_every_ring(
    browser: Any, live_server: LiveServer, seeded: SeededJobs, tmp_path: Path
) -> None:
    response = httpx.get(f"{live_server.url}/api/v1/jobs/{seeded.finished}/map.html")
    assert response.status_code == 200
    assert response.headers["content-type"].startswith("text/html")
    page_html = response.text
    assert not EXTERNAL_ASSET.search(page_html), "a script or stylesheet would come from the network"
    assert urls_in(page_html) <= LEAFLET_OWN_URLS, "no URL beyond those inside Leaflet's own code"
    saved = tmp_path / "job.html"
    saved.write_text(page_html, encoding="utf-8")

    context = browser.new_context(viewport={"width": 1100, "height": 750}, offline=True)
    asked: list[str] = []

    def only_the_file(route: Any) -> None:
        asked.append(route.request.url)
        if route.request.url.startswith("file://"):
            route.continue_()
        else:
            route.abort()

    context.route("**/*", only_the_file)
    errors: list[str] = []
    pg = context.new_page()
    pg.on("pageerror", lambda e: errors.append(str(e)))
    try:
        pg.goto(saved.as_uri())
        pg.wait_for_selector(".leaflet-overlay-pane path")
        screenshot(pg, "map-html-offline.png")
        assert [u for u in asked if not u.startswith("file://")] == []
        assert errors == []
        for alt, colour in ring_colours(seeded.result).items():
            assert pg.locator(f".leaflet-overlay-pane path[stroke='{colour}']").count() >= 1, alt
        assert pg.locator(".tubes-legend .legend-ring").count() == len(ring_colours(seeded.result))
        assert pg.locator(".leaflet-control-scale-line").count() >= 1
        assert pg.locator(".graticule-label").count() >= 2
    finally:
        context.close()


def test_map_html_download_is_an_attachment(live_server: LiveServer, seeded: SeededJobs) -> None:
    response = httpx.get(f"{live_server.url}/api/v1/jobs/{seeded.finished}/map.html?download=1")
    assert response.status_code == 200
    assert response.headers["content-disposition"].startswith("attachment")


@pytest.mark.parametrize(
    ("which", "status", "says"),
    [("missing", 404, "There is no job"), ("failed", 409, "failed"), ("running", 409, "running")],
)
def test_map_html_of_a_job_without_a_map_says_why(
    live_server: LiveServer, seeded: SeededJobs, which: str, status: int, says: str
) -> None:
    job_id = {"missing": "no-such-job", "failed": seeded.failed, "running": seeded.running}[which]
    response = httpx.get(f"{live_server.url}/api/v1/jobs/{job_id}/map.html")
    assert response.status_code == status
    assert says in response.text
    if which == "failed":
        assert seeded.failed_error in response.text


def test_server_exposes_the_empty_tile_url(live_server: LiveServer) -> None:
    config = httpx.get(f"{live_server.url}/api/v1/config").json()
    assert config["tile_url"] == ""


def test_page_and_assets_are_served_and_nothing_else(live_server: LiveServer) -> None:
    page = httpx.get(live_server.url + "/").text
    assert page.count("/web/vendor/leaflet/leaflet.js") == 1
    assert '<script type="module" src="/web/js/main.js">' in page
    modules = sorted(p.name for p in (LEAFLET_DIR.parents[1] / "js").glob("*.js"))
    assert {"main.js", "form.js", "jobs.js", "layers.js", "controls.js", "basemap.js", "palette.js"} <= set(modules)
    for asset in (
        "style.css",
        "graticule.js",
        "vendor/leaflet/leaflet.css",
        "vendor/leaflet/LICENSE",
        *(f"js/{m}" for m in modules),
    ):
        assert httpx.get(f"{live_server.url}/web/{asset}").status_code == 200, asset
    for escape in ("../app/config.py", "%2e%2e/app/config.py", "..%2fapp%2fconfig.py", "nope.js"):
        assert httpx.get(f"{live_server.url}/web/{escape}").status_code == 404, escape


def test_tile_url_setting(monkeypatch: pytest.MonkeyPatch) -> None:
    from app.config import get_settings

    monkeypatch.delenv("TUBES_TILE_URL", raising=False)
    assert get_settings().tile_url.startswith("https://tile.openstreetmap.org/")
    monkeypatch.setenv("TUBES_TILE_URL", "")
    assert get_settings().tile_url == ""
    monkeypatch.setenv("TUBES_TILE_URL", "http://tiles.example/{z}/{x}/{y}.png")
    assert get_settings().tile_url == "http://tiles.example/{z}/{x}/{y}.png"


def test_builder_without_basemap_references_nothing_outside() -> None:
    page_html = build_map_html(synthetic_tube(), None)
    assert not EXTERNAL_ASSET.search(page_html)
    assert urls_in(page_html) <= LEAFLET_OWN_URLS
    assert not re.search(r"jsdelivr|cdnjs|unpkg|bootstrapcdn|code\.jquery", page_html)
    assert "L.tileLayer(" not in page_html
    assert "TubesGraticule.attach(" in page_html


def test_builder_with_basemap_uses_only_that_url() -> None:
    url = "http://127.0.0.1:9/tiles/{z}/{x}/{y}.png"
    page_html = build_map_html(synthetic_tube(), url)
    assert url in page_html
    assert not EXTERNAL_ASSET.search(page_html)


def test_builder_copes_with_any_subset() -> None:
    tube = synthetic_tube()
    simulate = {
        "type": "FeatureCollection",
        "features": [f for f in tube["features"] if f["properties"]["kind"] in ("nominal", "landing")],
    }
    assert "Landing" in build_map_html(simulate, None)
    hulls = {
        "type": "FeatureCollection",
        "features": [
            {**f, "properties": {"kind": "hull", "altitude_m": f["properties"]["altitude_m"]}}
            for f in tube["features"]
            if f["properties"]["kind"] == "ring"
        ]
        + [f for f in tube["features"] if f["properties"]["kind"] == "montecarlo"],
    }
    assert "MC hull" in build_map_html(hulls, None)
    assert "nothing to draw" in build_map_html({"type": "FeatureCollection", "features": []}, None)


def test_altitude_colours_span_the_palette() -> None:
    from app.export.palette import stops

    assert altitude_colour(0, 0, 10) == "#440154"
    assert altitude_colour(10, 0, 10) == stops("standard")[-1] == "#7ad151", "viridis up to 0.8: no light yellow"
    assert altitude_colour(5, 5, 5) == altitude_colour(0, -1, 1)
    assert altitude_colour(0, 0, 10, "contrast") == "#000000"


def test_config_endpoint_reports_the_tile_url_setting(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    from fastapi.testclient import TestClient

    from app.api.main import create_app

    monkeypatch.setenv("TUBES_TILE_URL", "http://127.0.0.1:9/{z}/{x}/{y}.png")
    monkeypatch.setenv("TUBES_API_KEYS", "k")
    monkeypatch.setenv("TUBES_DATA_DIR", str(tmp_path))
    monkeypatch.delenv("DATABASE_URL", raising=False)
    monkeypatch.delenv("REDIS_URL", raising=False)
    client = TestClient(create_app())  # no lifespan: the config route needs neither store nor broker
    config = client.get("/api/v1/config").json()
    assert config["tile_url"] == "http://127.0.0.1:9/{z}/{x}/{y}.png"
    assert config["tile_attribution"]
