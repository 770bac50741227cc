"""What an import needs beyond the file: the format, the deployment's place, time and altitude, the ground."""

from __future__ import annotations

from dataclasses import dataclass
from datetime import datetime


@dataclass(frozen=True)
class ImportOptions:
    """What the importer needs beyond the file.

    Attributes
    ----------
    format : one of FORMATS, or None to detect it from the content.
    latitude_deg, longitude_deg, time_utc : the deployment's point and UTC time (grids need them when
        the file has more than one; a page of several soundings needs the time).
    ground_m : ground altitude ASL, m (AGL heights; grid levels below it are dropped).
    deployment_altitude_m : flags data that stop below the deployment; bounds the spread fit.
    """

    format: str | None = None
    latitude_deg: float | None = None
    longitude_deg: float | None = None
    time_utc: datetime | None = None
    ground_m: float | None = None
    deployment_altitude_m: float | None = None
