"""What the analyses (Monte Carlo, Sobol, the tube) call: the descent-model protocol.

An :class:`app.engine.Case` satisfies it (its methods run the 9-DOF engine); so does any stand-in map
with the same attributes and methods, such as :class:`app.engine.reach.LinearMap`, whose image is
known exactly. The analyses call the methods and never ask which one they have.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol

import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:
    from app.engine.simulation import BatchResult

FloatArray = NDArray[np.float64]
#: A progress callback: fraction done 0..1 and a stage name.
Progress = Callable[[float, str], None]


class ParameterLike(Protocol):
    """An uncertain parameter: name, half width of the box, distribution and Gaussian sigma."""

    @property
    def name(self) -> str: ...

    @property
    def half_width(self) -> float: ...

    @property
    def distribution(self) -> str: ...

    @property
    def sigma(self) -> float: ...


class DeploymentLike(Protocol):
    @property
    def altitude_m(self) -> float: ...


class DescentModel(Protocol):
    """A map from deviation rows U (N, k) to crossings of altitudes, plus what frames the problem.

    Attributes
    ----------
    uncertainty : sequence of ParameterLike
        The k parameters, in the order of U's columns.
    ground_altitude_m : float
        The landing altitude, m above sea level.
    deployment : object with ``altitude_m``
        The nominal start altitude, m above sea level.
    """

    @property
    def uncertainty(self) -> Sequence[ParameterLike]: ...

    @property
    def ground_altitude_m(self) -> float: ...

    @property
    def deployment(self) -> DeploymentLike: ...

    def simulate_batch(self, U: FloatArray, altitudes_m: Sequence[float]) -> BatchResult:
        """Crossings of every altitude for every row of U: (N, A) ``east_m``, ``north_m`` (m) and
        ``time_s`` (s), NaN where not crossed, and ``failed`` (N,)."""
        ...

    def nominal_track(self) -> tuple[FloatArray, FloatArray, FloatArray]:
        """East, north and altitude (m) of the nominal descent (u = 0)."""
        ...

    def enu_to_lonlat(self, east_m: FloatArray, north_m: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Local east/north (m) to longitude/latitude (deg)."""
        ...


@dataclass(frozen=True)
class MapParameter:
    """An uncertain parameter of a stand-in map (any name and unit; a Case's are spec-validated).

    Attributes
    ----------
    name, unit : str
    half_width : float
        Half width of the box, in ``unit``.
    distribution : {"gaussian", "uniform"}
    sigma_value : float or None
        Gaussian standard deviation; None for half_width / 3.
    """

    name: str
    unit: str
    half_width: float
    distribution: str = "gaussian"
    sigma_value: float | None = None

    @property
    def sigma(self) -> float:
        """Standard deviation used for Gaussian sampling."""
        return self.sigma_value if self.sigma_value is not None else self.half_width / 3.0
