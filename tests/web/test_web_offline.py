"""Offline: the page, /docs and /redoc load with the network blocked; the world layer stands in for
tiles that do not load, and a provider whose tiles are not shown is not credited."""

from __future__ import annotations

from typing import Any

import httpx
import pytest
from web_support import DESKTOP, LiveServer, PageRecord, SeededJobs, block_network, free_port, screenshot

pytestmark = pytest.mark.timeout(120)


@pytest.mark.parametrize("path", ["/", "/docs", "/redoc"])
def test_nothing_leaves_the_machine_when_page_docs_and_redoc_load(
    browser: Any, live_server: LiveServer, seeded: SeededJobs, path: str
) -> None:
    context = browser.new_context(viewport=DESKTOP)
    record = PageRecord()
    block_network(context, record)
    pg = context.new_page()
    pg.on("request", lambda r: record.requests.append(r.url))
    pg.on("pageerror", lambda e: record.errors.append(str(e)))
    try:
        pg.goto(live_server.url + path + (f"#job={seeded.finished}" if path == "/" else ""))
        if path == "/":
            pg.wait_for_selector("path.tube-ring")
            pg.wait_for_selector("body[data-world='1']")
        elif path == "/docs":
            pg.wait_for_selector(".swagger-ui .opblock", timeout=20_000)
            assert pg.locator(".swagger-ui .opblock").count() >= 5
        else:
            pg.wait_for_selector("[role=navigation], .menu-content", timeout=20_000)
            pg.wait_for_function("document.body.innerText.includes('/api/v1/jobs')", timeout=20_000)
        pg.wait_for_timeout(800)  # late loads (fonts, workers, validators) would show up here
        screenshot(pg, f"offline{path.replace('/', '-') or '-page'}.png")
        assert record.blocked == [], f"requests that would leave the machine: {record.blocked}"
        assert record.foreign() == []
        assert record.errors == []
    finally:
        context.close()


def test_docs_assets_are_vendored(live_server: LiveServer) -> None:
    docs = httpx.get(live_server.url + "/docs").text
    redoc = httpx.get(live_server.url + "/redoc").text
    assert "/web/vendor/swagger-ui/swagger-ui-bundle.js" in docs and "cdn" not in docs.lower()
    assert "/web/vendor/redoc/redoc.standalone.js" in redoc and "fonts.googleapis" not in redoc
    for asset in (
        "swagger-ui/swagger-ui-bundle.js",
        "swagger-ui/swagger-ui.css",
        "swagger-ui/LICENSE",
        "redoc/redoc.standalone.js",
        "redoc/LICENSE",
        "world-atlas/countries-50m.json",
        "world-atlas/LICENSE",
        "topojson-client/topojson-client.min.js",
        "topojson-client/LICENSE",
    ):
        assert httpx.get(f"{live_server.url}/web/vendor/{asset}").status_code == 200, asset


def test_world_layer_is_the_background_without_tiles(
    page: tuple[Any, PageRecord], live_server: LiveServer, seeded: SeededJobs
) -> None:
    pg, _ = page
    pg.goto(f"{live_server.url}/#job={seeded.finished}")
    pg.wait_for_selector("body[data-world='1']")
    assert pg.locator(".leaflet-world-pane canvas").count() == 1
    # Land is painted: the pixel at the tube (Inner Mongolia) is the land colour, not the sea.
    colour = pg.evaluate(
        """() => { const c = document.querySelector('.leaflet-world-pane canvas');
                   const d = c.getContext('2d').getImageData(c.width / 2, c.height / 2, 1, 1).data;
                   return [d[0], d[1], d[2], d[3]]; }"""
    )
    assert colour[3] == 255 and colour[:3] == [0xF4, 0xF1, 0xE8]
    assert "Natural Earth" in pg.inner_text(".leaflet-control-attribution")
    assert pg.locator("img.leaflet-tile").count() == 0


def test_tiles_that_do_not_load_are_not_asked_again_nor_credited(
    page: tuple[Any, PageRecord], live_server: LiveServer, seeded: SeededJobs
) -> None:
    pg, record = page
    dead = f"http://127.0.0.1:{free_port()}/tiles/{{z}}/{{x}}/{{y}}.png"  # nothing listens there
    # The server under test has no basemap; answer the page's config as a server with one would.
    pg.route("**/api/v1/config", lambda route: route.fulfill(json={"tile_url": dead, "tile_attribution": "Dead tiles"}))
    pg.goto(f"{live_server.url}/#job={seeded.finished}")
    pg.wait_for_selector("body[data-basemap='offline']")
    pg.wait_for_selector("path.tube-ring")
    pg.mouse.move(900, 450)
    pg.mouse.wheel(0, -400)  # zooming would ask for a new screenful of tiles if a layer were there
    pg.wait_for_timeout(800)
    tile_requests = [u for u in record.requests if "/tiles/" in u]
    assert len(tile_requests) == 1, tile_requests
    assert "Dead tiles" not in pg.inner_text(".leaflet-control-attribution")
    assert pg.locator("img.leaflet-tile").count() == 0
    screenshot(pg, "offline-dead-tiles.png")
