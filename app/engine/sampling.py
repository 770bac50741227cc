"""Sampling of the uncertainty vector u (deviations from the case's base values).

Conventions (DESIGN.md, "Boundaries"): u is expressed in the case's declared units, nominal u = 0,
bounds [-half_width, +half_width]. A Gaussian parameter has sigma = half_width / 3 unless the case
gives its own sigma, and is truncated at the bounds; a uniform parameter is uniform on the bounds.

Every design is built the same way: first points in the unit cube [0, 1)^k (pseudo-random or a
scrambled Sobol' sequence), then each column is pushed through the inverse CDF of its parameter's
distribution. The Sobol' sensitivity analysis reuses :func:`unit_to_deviation` on SALib's unit-cube
samples, so Monte Carlo and sensitivity share one mapping.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray
from scipy import stats
from scipy.stats import qmc

from app.engine.descent_model import ParameterLike
from app.engine.errors import CaseError

Design = Literal["random", "sobol"]
DISTRIBUTIONS = ("gaussian", "uniform")
SeedLike = int | np.random.Generator | None

__all__ = [
    "DISTRIBUTIONS",
    "Design",
    "ParameterLike",
    "SamplingError",
    "SeedLike",
    "UncertainSpec",
    "as_specs",
    "bounds",
    "check_count",
    "sample_deviations",
    "select_parameters",
    "unit_samples",
    "unit_to_deviation",
]


class SamplingError(CaseError):
    """Bad sampling input; ``field`` names the offending spec field (the service answers 422)."""


@dataclass(frozen=True)
class UncertainSpec:
    """A validated, sampling-ready copy of one uncertain parameter.

    Attributes
    ----------
    name : str
        Parameter name (Table 1 of the paper, e.g. ``wind_direction_deg``).
    half_width : float
        Half width of the bounds, in the parameter's unit; u lies in [-half_width, +half_width].
    distribution : {"gaussian", "uniform"}
        Gaussian is truncated at the bounds.
    sigma : float
        Standard deviation of the untruncated Gaussian, in the parameter's unit (unused if uniform).
    """

    name: str
    half_width: float
    distribution: str
    sigma: float

    def ppf(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        """Map unit-interval quantiles ``q`` to deviations u in the parameter's unit."""
        q = np.asarray(q, dtype=np.float64)
        if self.half_width == 0.0:
            # A pinned parameter: every quantile maps to the nominal value.
            return np.zeros_like(q)
        if self.distribution == "uniform":
            return (2.0 * q - 1.0) * self.half_width
        bound = self.half_width / self.sigma
        out = stats.truncnorm.ppf(q, -bound, bound, loc=0.0, scale=self.sigma)
        # ppf(0) and ppf(1) are the bounds themselves; clip guards round-off just outside them.
        return np.clip(np.asarray(out, dtype=np.float64), -self.half_width, self.half_width)

    def variance(self) -> float:
        """Variance of u under this distribution, in the parameter's unit squared."""
        if self.half_width == 0.0:
            return 0.0
        if self.distribution == "uniform":
            return self.half_width**2 / 3.0
        bound = self.half_width / self.sigma
        return float(stats.truncnorm.var(-bound, bound, loc=0.0, scale=self.sigma))


def _spec_from(param: ParameterLike, index: int) -> UncertainSpec:
    field = f"uncertainty[{index}]"
    name = str(param.name)
    half_width = float(param.half_width)
    if not math.isfinite(half_width) or half_width < 0.0:
        raise SamplingError(f"{field}.half_width", f"must be a finite number >= 0, got {param.half_width!r}")
    distribution = str(param.distribution)
    if distribution not in DISTRIBUTIONS:
        raise SamplingError(
            f"{field}.distribution", f"must be one of {', '.join(DISTRIBUTIONS)}, got {distribution!r}"
        )
    sigma_raw = getattr(param, "sigma", None)
    sigma = half_width / 3.0 if sigma_raw is None else float(sigma_raw)
    if distribution == "gaussian" and half_width > 0.0 and (not math.isfinite(sigma) or sigma <= 0.0):
        raise SamplingError(f"{field}.sigma", f"must be a finite number > 0, got {sigma_raw!r}")
    return UncertainSpec(name=name, half_width=half_width, distribution=distribution, sigma=sigma)


def as_specs(params: Sequence[ParameterLike]) -> tuple[UncertainSpec, ...]:
    """Validate uncertain parameters and return sampling-ready specs in the same order.

    Raises
    ------
    SamplingError
        On a negative or non-finite half width, an unknown distribution, a non-positive sigma or a
        repeated name; ``field`` is e.g. ``"uncertainty[3].half_width"``.
    """
    specs = tuple(_spec_from(p, i) for i, p in enumerate(params))
    seen: set[str] = set()
    for i, spec in enumerate(specs):
        if spec.name in seen:
            raise SamplingError(f"uncertainty[{i}].name", f"parameter {spec.name!r} appears twice")
        seen.add(spec.name)
    return specs


def select_parameters(
    specs: Sequence[UncertainSpec], names: Sequence[str] | None, field: str = "parameters"
) -> NDArray[np.int64]:
    """Column indices (in case order) of the named parameters; all of them if ``names`` is None.

    Raises
    ------
    SamplingError
        If a name is not an uncertain parameter of the case, is repeated, or the list is empty.
    """
    if names is None:
        return np.arange(len(specs), dtype=np.int64)
    known = [s.name for s in specs]
    if len(names) == 0:
        raise SamplingError(field, "must name at least one parameter")
    idx: list[int] = []
    for j, name in enumerate(names):
        if name not in known:
            raise SamplingError(f"{field}[{j}]", f"unknown parameter {name!r}; known: {', '.join(known)}")
        if known.index(name) in idx:
            raise SamplingError(f"{field}[{j}]", f"parameter {name!r} appears twice")
        idx.append(known.index(name))
    # Keep the case order so that u columns never get permuted.
    return np.asarray(sorted(idx), dtype=np.int64)


def bounds(specs: Sequence[UncertainSpec]) -> NDArray[np.float64]:
    """Bounds of u as a (k, 2) array [[-half_width, +half_width], ...] in the parameters' units."""
    hw = np.array([s.half_width for s in specs], dtype=np.float64)
    return np.column_stack([-hw, hw])


def check_count(n: object, field: str = "n", *, minimum: int = 1, budget: int | None = None) -> int:
    """Validate a sample count and return it as an int.

    Raises
    ------
    SamplingError
        If ``n`` is not an integer, is below ``minimum`` or above ``budget``.
    """
    if isinstance(n, bool) or not isinstance(n, int | np.integer):
        raise SamplingError(field, f"must be an integer, got {n!r}")
    count = int(n)
    if count < minimum:
        raise SamplingError(field, f"must be >= {minimum}, got {count}")
    if budget is not None and count > budget:
        raise SamplingError(field, f"{count} simulations exceed the job budget of {budget}")
    return count


def _rng(seed: SeedLike) -> np.random.Generator:
    # Passing a Generator through lets callers chain draws; an int gives a reproducible stream.
    return seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)


def unit_samples(n: int, k: int, seed: SeedLike = 0, design: Design = "random") -> NDArray[np.float64]:
    """Points in the open unit cube, shape (n, k).

    Parameters
    ----------
    n, k : int
        Number of points and of dimensions.
    seed : int or numpy.random.Generator or None
        Same int seed gives identical points.
    design : {"random", "sobol"}
        ``"random"``: independent uniforms. ``"sobol"``: scrambled Sobol' sequence
        (scipy.stats.qmc.Sobol). A Sobol' design keeps its balance properties only for n a power of
        two; other n take the first n points of the next power of two (still low discrepancy).
    """
    n = check_count(n, "n")
    rng = _rng(seed)
    if design == "random":
        return rng.random((n, k))
    if design == "sobol":
        sampler = qmc.Sobol(d=k, scramble=True, rng=rng)
        m = max(0, math.ceil(math.log2(n)))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", category=UserWarning)
            pts = sampler.random_base2(m)[:n]
        return np.asarray(pts, dtype=np.float64)
    raise SamplingError("design", f"must be 'random' or 'sobol', got {design!r}")


def unit_to_deviation(specs: Sequence[UncertainSpec], unit: NDArray[np.float64]) -> NDArray[np.float64]:
    """Map unit-cube points (n, k) to deviations u (n, k) through each parameter's inverse CDF."""
    unit = np.asarray(unit, dtype=np.float64)
    if unit.ndim != 2 or unit.shape[1] != len(specs):
        raise ValueError(f"unit samples must have shape (n, {len(specs)}), got {unit.shape}")
    out = np.empty_like(unit)
    for j, spec in enumerate(specs):
        out[:, j] = spec.ppf(unit[:, j])
    return out


def sample_deviations(
    params: Sequence[ParameterLike],
    n: int,
    seed: SeedLike = 0,
    design: Design = "random",
    names: Sequence[str] | None = None,
) -> NDArray[np.float64]:
    """Sample the uncertainty vector: deviations u of shape (n, k) in case order.

    Parameters
    ----------
    params : sequence of UncertainParameter
        ``case.uncertainty``.
    n : int
        Number of samples.
    seed : int or numpy.random.Generator or None
        Same seed, same samples.
    design : {"random", "sobol"}
        Pseudo-random or scrambled Sobol' points, mapped through each parameter's inverse CDF.
    names : sequence of str, optional
        Vary only these parameters; the others stay at u = 0 (nominal).

    Returns
    -------
    numpy.ndarray
        u, shape (n, len(params)), each column within [-half_width, +half_width].
    """
    specs = as_specs(params)
    cols = select_parameters(specs, names)
    unit = unit_samples(n, len(cols), seed, design)
    u = np.zeros((unit.shape[0], len(specs)), dtype=np.float64)
    u[:, cols] = unit_to_deviation([specs[c] for c in cols], unit)
    return u
