"""Sampling of the uncertainty vector: distributions, bounds, designs, seeding, bad input."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
from scipy import stats

from app.engine.errors import CaseError
from app.engine.sampling import (
    SamplingError,
    as_specs,
    bounds,
    sample_deviations,
    unit_samples,
    unit_to_deviation,
)


def param(
    name: str, half_width: float, distribution: str = "gaussian", sigma: float | None = None
) -> SimpleNamespace:
    return SimpleNamespace(
        name=name,
        half_width=half_width,
        distribution=distribution,
        sigma=half_width / 3.0 if sigma is None else sigma,
    )


PARAMS = (
    param("wind_direction_deg", 15.0),
    param("wind_speed_pct", 5.0, "uniform"),
    param("density_pct", 30.0, sigma=20.0),
    param("mass_kg", 0.0),
)


def test_same_seed_same_samples_and_other_seed_differs() -> None:
    for design in ("random", "sobol"):
        a = sample_deviations(PARAMS, 500, seed=7, design=design)
        b = sample_deviations(PARAMS, 500, seed=7, design=design)
        c = sample_deviations(PARAMS, 500, seed=8, design=design)
        np.testing.assert_array_equal(a, b)
        assert not np.array_equal(a, c)


def test_generator_seed_is_accepted_and_advances() -> None:
    rng = np.random.default_rng(3)
    a = sample_deviations(PARAMS, 100, seed=rng)
    b = sample_deviations(PARAMS, 100, seed=rng)
    assert not np.array_equal(a, b)
    np.testing.assert_array_equal(a, sample_deviations(PARAMS, 100, seed=np.random.default_rng(3)))


@pytest.mark.parametrize("design", ["random", "sobol"])
def test_samples_stay_in_bounds_and_follow_their_laws(design: str) -> None:
    n = 2**15
    u = sample_deviations(PARAMS, n, seed=1, design=design)
    lim = bounds(as_specs(PARAMS))
    assert u.shape == (n, 4)
    assert np.all(u >= lim[:, 0]) and np.all(u <= lim[:, 1])
    # Truncated Gaussian with sigma = half_width / 3 (default) and with an explicit sigma.
    for j, hw, sigma in ((0, 15.0, 5.0), (2, 30.0, 20.0)):
        law = stats.truncnorm(-hw / sigma, hw / sigma, loc=0.0, scale=sigma)
        assert stats.kstest(u[:, j], law.cdf).pvalue > 1e-3
        assert u[:, j].std() == pytest.approx(law.std(), rel=0.02)
    # Uniform on the bounds.
    assert stats.kstest(u[:, 1], stats.uniform(-5.0, 10.0).cdf).pvalue > 1e-3
    # A pinned parameter (half width 0) stays nominal.
    assert np.all(u[:, 3] == 0.0)


def test_explicit_sigma_is_wider_than_default() -> None:
    wide = sample_deviations([param("a", 30.0, sigma=20.0)], 20000, seed=0)
    narrow = sample_deviations([param("a", 30.0)], 20000, seed=0)
    assert wide.std() > 1.5 * narrow.std()


def test_sobol_design_is_stratified_for_powers_of_two() -> None:
    n = 256
    unit = unit_samples(n, 3, seed=5, design="sobol")
    # A (scrambled) Sobol' net puts exactly one point in each of the n equal bins of every axis.
    for j in range(3):
        counts = np.bincount(np.floor(unit[:, j] * n).astype(int), minlength=n)
        assert np.all(counts == 1)
    # Random points almost surely do not.
    rnd = unit_samples(n, 3, seed=5, design="random")
    assert not np.all(np.bincount(np.floor(rnd[:, 0] * n).astype(int), minlength=n) == 1)


def test_sobol_design_accepts_other_sizes() -> None:
    assert unit_samples(1000, 2, seed=0, design="sobol").shape == (1000, 2)


def test_unit_to_deviation_maps_quantiles_through_inverse_cdf() -> None:
    specs = as_specs([param("g", 9.0), param("u", 2.0, "uniform")])
    out = unit_to_deviation(specs, np.array([[0.5, 0.5], [0.0, 0.0], [1.0, 1.0], [0.75, 0.75]]))
    np.testing.assert_allclose(out[0], [0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(out[1], [-9.0, -2.0])
    np.testing.assert_allclose(out[2], [9.0, 2.0])
    assert out[3, 1] == pytest.approx(1.0)
    assert out[3, 0] == pytest.approx(stats.truncnorm.ppf(0.75, -3, 3, scale=3.0))


def test_subset_of_names_keeps_others_nominal() -> None:
    u = sample_deviations(PARAMS, 200, seed=0, names=["density_pct"])
    assert np.all(u[:, [0, 1, 3]] == 0.0)
    assert np.std(u[:, 2]) > 0.0


def test_negative_half_width_names_the_field() -> None:
    with pytest.raises(SamplingError) as err:
        sample_deviations([param("a", 1.0), param("b", -1.0)], 10)
    assert err.value.field == "uncertainty[1].half_width"
    assert isinstance(err.value, CaseError) and isinstance(err.value, ValueError)


def test_unknown_parameter_name_names_the_field() -> None:
    with pytest.raises(SamplingError) as err:
        sample_deviations(PARAMS, 10, names=["density_pct", "moon_phase"])
    assert err.value.field == "parameters[1]"
    assert "moon_phase" in str(err.value)


def test_bad_distribution_and_count() -> None:
    with pytest.raises(SamplingError) as err:
        sample_deviations([param("a", 1.0, "cauchy")], 10)
    assert err.value.field == "uncertainty[0].distribution"
    for bad in (0, -5, 2.5, True):
        with pytest.raises(SamplingError) as err:
            sample_deviations(PARAMS, bad)  # type: ignore[arg-type]
        assert err.value.field == "n"
    with pytest.raises(SamplingError) as err:
        sample_deviations(PARAMS, 10, design="latin")  # type: ignore[arg-type]
    assert err.value.field == "design"
