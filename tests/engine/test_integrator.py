"""The faster engine's parts, each against something it did not produce: the W-method's order and its
structured solve against dense linear algebra, the hinge solve against Newton's second law, the
density and wind tables against the closed forms, serial against parallel, failures per row."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from app.engine import load_case, simulate
from app.engine.atmosphere import (
    G0_MPS2,
    density_table,
    standard_atmosphere,
    standard_density_table,
)
from app.engine.dynamics import (
    NY,
    P_ADDED_MASS_ON,
    P_AERO_ON,
    P_CAPSULE_CG_M,
    P_CAPSULE_IXX,
    P_CAPSULE_MASS_KG,
    P_HINGE_DAMPING_NMS,
    S_CANOPY_MASS_KG,
    S_PACKED_MASS_KG,
    S_RISER_M,
    Air,
    Phase,
    quat_to_dcm,
    rhs,
)
from app.engine.integrate import (
    C_EXPLICIT_STEPS,
    C_W_STEPS,
    STATUS_DIVERGED,
    STATUS_LANDED,
    STATUS_SINGULAR,
    Batch,
    integrate_batch,
    integrate_serial,
)
from app.engine.rosenbrock import GAMMA, _tableau, factorise, solve, w_matvec, workspace
from app.engine.uncertainty import core_inputs
from app.engine.wind import NW, fill_wind_table, table_wind, wind_components_mps


def _random_unit_quaternion(rng: np.random.Generator) -> np.ndarray:
    q = rng.normal(size=4)
    return q / np.linalg.norm(q)


def _batch(inputs, levels, y0=None):  # type: ignore[no-untyped-def]
    n = inputs.y0.shape[0]
    rho = inputs.density
    return Batch(
        inputs.y0 if y0 is None else y0,
        np.zeros(n),
        np.zeros(n, dtype=np.int64),
        np.zeros(n),
        inputs.params,
        inputs.stages,
        rho.density_kg_m3,
        rho.base_altitude_m,
        1.0 / rho.step_m,
        inputs.wind_altitude_m,
        inputs.wind_east_mps,
        inputs.wind_north_mps,
        np.asarray(levels, dtype=np.float64),
    )


def test_ros34pw2_is_third_order_whatever_the_w_matrix() -> None:
    # A W-method keeps its order with any matrix in place of the Jacobian: here the exact one,
    # zero (the method becomes explicit) and a wrong one. Checked on a nonlinear oscillator
    # against scipy at 1e-13, with the transformed coefficients the engine uses.
    g, alpha, a, c, m, _ = _tableau()
    assert g == GAMMA
    A = np.zeros((4, 4))
    C = np.zeros((4, 4))
    k = 0
    for i in range(4):
        for j in range(i):
            A[i, j] = a[k]
            C[i, j] = c[k]
            k += 1

    def f(y: np.ndarray) -> np.ndarray:
        return np.array([-y[1] + 0.5 * math.sin(y[0]), y[0] - 0.3 * y[1] ** 2])

    def jac(y: np.ndarray) -> np.ndarray:
        return np.array([[0.5 * math.cos(y[0]), -1.0], [1.0, -0.6 * y[1]]])

    y0 = np.array([1.0, 0.5])
    ref = solve_ivp(lambda t, y: f(y), (0.0, 2.0), y0, rtol=1e-13, atol=1e-13).y[:, -1]
    for W in (jac, lambda y: np.zeros((2, 2)), lambda y: jac(y) + np.array([[0.7, 0.2], [-0.4, 1.1]])):
        errors = []
        for n in (20, 40, 80):
            h = 2.0 / n
            y = y0.copy()
            for _ in range(n):
                M = np.eye(2) / (h * g) - W(y)
                u: list[np.ndarray] = []
                for i in range(4):
                    stage = y + sum(A[i, j] * u[j] for j in range(i))
                    u.append(np.linalg.solve(M, f(stage) + sum(C[i, j] / h * u[j] for j in range(i))))
                y = y + sum(m[i] * u[i] for i in range(4))
            errors.append(np.linalg.norm(y - ref))
        orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
        assert np.all(orders > 2.8), orders
    assert alpha[0] == 0.0 and alpha[3] == pytest.approx(1.0)


def test_structured_w_solve_equals_a_dense_solve_of_the_whole_matrix() -> None:
    rng = np.random.default_rng(7)
    dyn = [3, 4, 5, 10, 11, 12, 17, 18, 19]
    for _ in range(6):
        y = rng.normal(size=NY)
        y[6:10] = _random_unit_quaternion(rng)
        y[13:17] = _random_unit_quaternion(rng)
        Jd = rng.normal(size=(9, NY)) * rng.uniform(0.1, 30.0)
        Jd[:, 0:2] = 0.0
        h = rng.uniform(0.01, 3.0)
        # W assembled independently: p' = v, q' = (1/2) q (x) (0, omega), dynamic rows Jd.
        Wm = np.zeros((NY, NY))
        Wm[0:3, 3:6] = np.eye(3)
        for iq, iw in ((6, 10), (13, 17)):
            for col in range(7):
                e = np.zeros(NY)
                e[iq + col if col < 4 else iw + col - 4] = 1.0
                q = y[iq : iq + 4] if col >= 4 else e[iq : iq + 4]
                w = y[iw : iw + 3] if col < 4 else e[iw : iw + 3]
                qw, qx, qy, qz = q
                Wm[iq : iq + 4, iq + col if col < 4 else iw + col - 4] = 0.5 * np.array(
                    [-qx * w[0] - qy * w[1] - qz * w[2], qw * w[0] + qy * w[2] - qz * w[1],
                     qw * w[1] + qz * w[0] - qx * w[2], qw * w[2] + qx * w[1] - qy * w[0]]
                )  # fmt: skip
        Wm[dyn, :] = Jd
        M = np.eye(NY) / (h * GAMMA) - Wm
        ws = workspace(np.empty(NY), np.empty(NY), np.empty(NY))
        ws.Jd[:] = Jd
        assert factorise(h, y, ws)
        b = rng.normal(size=NY)
        u = b.copy()
        solve(h, ws, u)
        np.testing.assert_allclose(u, np.linalg.solve(M, b), rtol=1e-9, atol=1e-12 * np.abs(u).max())
        v = rng.normal(size=NY)
        out = np.empty(NY)
        w_matvec(y, Jd, v, out)
        np.testing.assert_allclose(out, Wm @ v, rtol=1e-12, atol=1e-12)


def test_hinge_solve_obeys_newtons_second_law_for_the_whole_system() -> None:
    # Without aerodynamics and added mass only gravity acts from outside: the hinge force is
    # internal, so m_c a_c + m_p a_P = (m_c + m_p) g for any state, whatever the block elimination did.
    case = load_case("ce5")
    inp = core_inputs(case)
    P = inp.params[0].copy()
    P[P_AERO_ON] = 0.0
    P[P_ADDED_MASS_ON] = 0.0
    P[P_HINGE_DAMPING_NMS] = 7.0  # internal too
    stage = inp.stages[0, 1]
    rho = inp.density
    W = np.empty((NW, inp.wind_altitude_m.size))
    fill_wind_table(inp.wind_altitude_m, inp.wind_east_mps, inp.wind_north_mps, 0.0, 1.0, W)
    rng = np.random.default_rng(3)
    Cc = np.empty((3, 3))
    Cp = np.empty((3, 3))
    mc = P[P_CAPSULE_MASS_KG] + stage[S_PACKED_MASS_KG]
    mp = stage[S_CANOPY_MASS_KG]
    lc = P[P_CAPSULE_CG_M]
    lp = stage[S_RISER_M]
    for _ in range(5):
        y = np.zeros(NY)
        y[0:6] = rng.normal(size=6) * [10, 10, 10, 5, 5, 5]
        y[2] += 3000.0
        y[6:10] = _random_unit_quaternion(rng)
        y[13:17] = _random_unit_quaternion(rng)
        y[10:13] = rng.normal(size=3)
        y[17:20] = rng.normal(size=3)
        dy = np.empty(NY)
        air = Air(rho.density_kg_m3, rho.base_altitude_m, 1.0 / rho.step_m, W)
        assert rhs(100.0, y, Phase(P, stage, 0.0, stage[S_PACKED_MASS_KG], air), dy)
        quat_to_dcm(y[6:10], Cc)
        quat_to_dcm(y[13:17], Cp)

        def point_acceleration(
            a_o: np.ndarray, C: np.ndarray, w: np.ndarray, alpha: np.ndarray, arm: float
        ) -> np.ndarray:
            rho_b = np.array([arm, 0.0, 0.0])
            return a_o + C @ (np.cross(alpha, rho_b) + np.cross(w, np.cross(w, rho_b)))

        ac = point_acceleration(dy[3:6], Cc, y[10:13], dy[10:13], lc)
        ap = point_acceleration(dy[3:6], Cp, y[17:20], dy[17:20], lp)
        total = mc * ac + mp * ap
        np.testing.assert_allclose(total, [0.0, 0.0, -(mc + mp) * G0_MPS2], atol=1e-9 * (mc + mp) * G0_MPS2)


def test_density_table_matches_the_closed_form_standard() -> None:
    table = standard_density_table()
    z = np.linspace(-500.0, 84_000.0, 200_011)  # off the grid points
    exact = standard_atmosphere(z)[2]
    rel = np.abs(table.at(z) / exact - 1.0)
    # Layer bases (geometric): the lapse rate jumps there, and linear interpolation across the kink
    # errs by up to (jump in d ln rho / dz) * step / 4, 2.5e-5 at the tropopause, within one step.
    bases = np.array([11_000.0, 20_000.0, 32_000.0, 47_000.0, 51_000.0, 71_000.0])
    bases = 6_356_766.0 * bases / (6_356_766.0 - bases)
    near = np.min(np.abs(z[:, None] - bases[None, :]), axis=1) < table.step_m
    assert rel[~near].max() < 5e-7  # step^2 / (8 H^2), H >= 5.4 km
    assert rel[near].max() < 3e-5
    # What drag integrates is the air column: through the CE-5 descent it is the same to 1e-7
    # (linear interpolation of a convex profile: step^2 / (12 H^2) on average, always above).
    col = (z >= 1000.0) & (z <= 12_000.0)
    assert abs(np.trapezoid(table.at(z[col]), z[col]) / np.trapezoid(exact[col], z[col]) - 1.0) < 1e-7
    assert table.at(-5_000.0) == table.density_kg_m3[0]  # held outside the grid
    assert table.at(200_000.0) == table.density_kg_m3[-1]


def test_density_table_from_samples_interpolates_an_exponential_exactly() -> None:
    z = np.array([1000.0, 2500.0, 7000.0, 12_000.0])
    rho = 1.2 * np.exp(-z / 8000.0)
    table = density_table(z, rho)
    probe = np.array([1003.0, 1777.7, 6999.0, 11_990.0])
    np.testing.assert_allclose(table.at(probe), 1.2 * np.exp(-probe / 8000.0), rtol=2e-7)
    assert table.base_altitude_m == 1000.0 and table.top_altitude_m >= 12_000.0
    for bad in ([1.0], [1.0, 1.0], [2.0, 1.0]):
        with pytest.raises(ValueError):
            density_table(bad, np.ones(len(bad)))
    with pytest.raises(ValueError):
        density_table([0.0, 1.0], [1.0, -1.0])


def test_prepared_wind_table_is_the_rotated_and_scaled_interpolated_profile() -> None:
    alts = np.array([1000.0, 2000.0, 3500.0, 9000.0])
    e, n = wind_components_mps([6.0, 12.0, 20.0, 40.0], [315.0, 300.0, 280.0, 270.0])
    rot, scale = math.radians(17.0), 1.07
    W = np.empty((NW, alts.size))
    fill_wind_table(alts, e, n, rot, scale, W)
    for z in (500.0, 1000.0, 1500.0, 2999.0, 3500.0, 8000.0, 12_000.0):
        we0 = np.interp(z, alts, e)
        wn0 = np.interp(z, alts, n)
        we, wn, dwe, dwn = table_wind(z, W)
        # Turning the FROM direction clockwise by rot turns the wind vector clockwise by rot.
        assert we == pytest.approx(scale * (math.cos(rot) * we0 + math.sin(rot) * wn0), abs=1e-12)
        assert wn == pytest.approx(scale * (-math.sin(rot) * we0 + math.cos(rot) * wn0), abs=1e-12)
        h = 0.5
        if alts[0] + h < z < alts[-1] - h and not np.any(np.abs(alts - z) < h):
            assert dwe == pytest.approx((table_wind(z + h, W)[0] - table_wind(z - h, W)[0]) / (2 * h), abs=1e-12)
            assert dwn == pytest.approx((table_wind(z + h, W)[1] - table_wind(z - h, W)[1]) / (2 * h), abs=1e-12)
    assert table_wind(math.nan, W)[0] == W[1, 0]  # no out-of-bounds search on NaN


def test_serial_and_parallel_paths_give_identical_rows() -> None:
    case = load_case("ce5")
    rng = np.random.default_rng(5)
    hw = np.array(case.half_widths)
    inp = core_inputs(case, np.clip(rng.normal(0.0, hw / 3.0, size=(3, hw.size)), -hw, hw))
    a = integrate_batch(_batch(inp, [5000.0, 1000.0]))
    b = integrate_serial(_batch(inp, [5000.0, 1000.0]))
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)


def test_a_steady_descent_is_stepped_by_the_w_method() -> None:
    # The speed comes from here: under the open main canopy the explicit method is parked at
    # 0.35 s by stability. If the hand-over broke, the engine would still be right but slow.
    case = load_case("ce5")
    out = integrate_serial(_batch(core_inputs(case), [1000.0]))
    counters = out[4][0]
    assert out[1][0] == STATUS_LANDED
    assert counters[C_W_STEPS] > 400  # of about 600 s of flight at the 1 s cap
    assert counters[C_EXPLICIT_STEPS] < 400  # against 1,800 with Dormand-Prince alone


def test_a_singular_and_a_diverging_row_fail_alone_in_a_batch() -> None:
    case = load_case("ce5")
    # All three rows start from the nominal descent's state at 300 s, under the open main canopy.
    tr = simulate(case)
    start = tr.start_state(int(np.searchsorted(tr.time_s, 300.0)))
    inp = core_inputs(case, np.zeros((3, len(case.uncertainty))))
    Y0, T0, K0, TS0 = start.rows(case, 3)
    Y0[2, 11] += 0.01  # a small extra pitch rate of the capsule
    params = inp.params.copy()
    params[1, P_CAPSULE_IXX] = 0.0  # no axial inertia: the mass matrix is singular
    # Negative hinge damping pumps energy into the relative swing: it grows exponentially until
    # the capsule's rates pass 1e3 rad/s, a fraction of a second later.
    params[2, P_HINGE_DAMPING_NMS] = -5000.0
    batch = _batch(inp, [3000.0, 1000.0], Y0)  # both below the start (4.8 km)
    batch = batch._replace(t0=T0, stage0=K0, stage_time0=TS0, params=params)
    crossings, status, _, _, _ = integrate_batch(batch)
    assert status.tolist() == [STATUS_LANDED, STATUS_SINGULAR, STATUS_DIVERGED]
    assert np.all(np.isfinite(crossings[0]))
    assert np.all(np.isnan(crossings[1:, -1]))  # neither failed row reports a landing


def test_a_day_profile_in_the_case_becomes_the_density_table() -> None:
    # The spec carries a sounding as atmosphere {"model": "profile", ...}; the engine reads it so.
    from app.engine import Case
    from app.engine.uncertainty import density_table_for

    z = [1000.0, 5000.0, 12_000.0]
    rho = [1.0, 0.7, 0.3]
    d = load_case("ce5").to_dict()
    d["atmosphere"] = {"model": "profile", "altitudes_m": z, "density_kg_m3": rho}
    table = density_table_for(Case.from_dict(d))
    np.testing.assert_allclose(table.at(np.array(z)), rho, rtol=1e-12)
    assert density_table_for(load_case("ce5")) is standard_density_table()


def test_the_compilation_cache_key_covers_every_compiled_module() -> None:
    # numba checks only a function's own file; the engine keys its cache on all of these instead
    # (app/engine/jit.py), so a module that compiles but is missing here could run stale code.
    from pathlib import Path

    import numba.core.config

    from app.engine import jit

    package = Path(jit.__file__).parent
    compiled = {p.name for p in package.rglob("*.py") if "from app.engine.jit import njit" in p.read_text()}
    assert compiled == set(jit.JIT_MODULES)
    assert numba.core.config.CACHE_DIR.endswith(f"engine-{jit._source_key()}")
