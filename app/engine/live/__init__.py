"""What a recovery team reads off beside the worst case (issue 14): probability regions of the
Monte Carlo cloud, hazard zones, crossing-time windows, and descents from a tracked state.

Pure functions on east/north metres (the case's local frame) and numpy arrays; GeoJSON features are
built by :mod:`app.engine.live.features`. See docs/live.md.
"""

from app.engine.live.hdr import HDR_LEVELS, ProbabilityRegion, highest_density_regions
from app.engine.live.windows import TimeWindow, time_window
from app.engine.live.zones import ZoneReport, clopper_pearson_interval, zone_reports

__all__ = [
    "HDR_LEVELS",
    "ProbabilityRegion",
    "TimeWindow",
    "ZoneReport",
    "clopper_pearson_interval",
    "highest_density_regions",
    "time_window",
    "zone_reports",
]
