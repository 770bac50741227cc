"""Sobol' variance-based sensitivity of the landing point to the uncertain parameters (paper section 3).

Two layers:

* :func:`sobol_analysis` is generic: any vectorised model ``f(X) -> Y`` of k inputs with known
  marginal distributions. It draws SALib's Saltelli/Sobol' design in the unit cube, maps it to the
  marginals through their inverse CDFs (:func:`app.engine.sampling.unit_to_deviation`), evaluates the
  model in chunks (one call per chunk) and estimates S1 and ST with bootstrap confidence intervals.
  The Ishigami tests run this very function.
* :func:`run_sobol` plugs in the capsule: one ``simulate_batch`` call per chunk, outputs the distance
  between the perturbed and the unbiased (u = 0) landing point, as the paper, plus east and north
  displacement from the nominal point at every requested altitude and at landing.

Rows whose model value is NaN (a failed simulation, an altitude not crossed) cannot be dropped one by
one: the estimators pair row j of A, B and every A_B^i. The whole group of base row j is dropped,
counted and reported per output.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray
from SALib.analyze import sobol as sobol_analyze
from SALib.sample import sobol as sobol_sample

from app.engine.descent_model import DescentModel, Progress
from app.engine.footprint import json_safe
from app.engine.montecarlo import resolve_altitudes
from app.engine.sampling import (
    SamplingError,
    SeedLike,
    UncertainSpec,
    as_specs,
    check_count,
    select_parameters,
    unit_to_deviation,
)

VectorModel = Callable[[NDArray[np.float64]], NDArray[np.float64]]

#: Default screening, per output: keep a parameter whose total index is >= 0.01 (its total effect
#: carries >= 10 % of the output's standard deviation, so about that share of a linearised boundary
#: shift; see docs/sensitivity.md for why variance shares understate boundary shares) ...
ST_THRESHOLD = 0.01
#: ... or that is needed to explain this share of the output's summed total indices (largest first).
CUMULATIVE_SHARE = 0.95
LANDING_OUTPUT = "landing_distance_m"

__all__ = [
    "CUMULATIVE_SHARE",
    "LANDING_OUTPUT",
    "ST_THRESHOLD",
    "SobolIndices",
    "SobolResult",
    "check_power_of_two",
    "run_sobol",
    "screen",
    "sobol_analysis",
    "sobol_unit_design",
]


def check_power_of_two(n: object, field: str = "n", budget: int | None = None, per_base: int = 1) -> int:
    """Validate a Sobol' base sample count: a power of two whose ``n * per_base`` runs fit ``budget``.

    Raises
    ------
    SamplingError
        With ``field`` set, on a non-integer, a non-power of two or a count over the budget.
    """
    count = check_count(n, field, minimum=2)
    if count & (count - 1):
        lower = 1 << (count.bit_length() - 1)
        raise SamplingError(field, f"must be a power of two for Sobol' sampling (e.g. {lower} or {2 * lower})")
    if budget is not None and count * per_base > budget:
        raise SamplingError(
            field,
            f"{count} x {per_base} = {count * per_base} simulations exceed the job budget of {budget}",
        )
    return count


@dataclass(frozen=True)
class SobolIndices:
    """First-order and total Sobol' indices of one scalar output.

    Attributes
    ----------
    output : str
        Output name, e.g. ``landing_distance_m`` or ``east_m@5000``.
    names : tuple of str
        Parameter names, in case order.
    S1, S1_conf, ST, ST_conf : (k,) arrays
        Indices and the half widths of their bootstrap confidence intervals (``conf_level``).
    n_base : int
        Base rows N used after dropping groups with NaN.
    n_dropped : int
        Base rows dropped because some run of their group gave NaN.
    variance : float
        Variance of the output over the A and B rows, in the output's unit squared.
    selected : tuple of str
        Parameters kept by the screening rule on this output.
    S2, S2_conf : (k, k) arrays or None
        Second-order indices (upper triangle) when requested, else None.
    """

    output: str
    names: tuple[str, ...]
    S1: NDArray[np.float64]
    S1_conf: NDArray[np.float64]
    ST: NDArray[np.float64]
    ST_conf: NDArray[np.float64]
    n_base: int
    n_dropped: int
    variance: float
    selected: tuple[str, ...] = ()
    S2: NDArray[np.float64] | None = None
    S2_conf: NDArray[np.float64] | None = None

    def to_json(self) -> dict[str, Any]:
        """JSON-able dict: names, S1, S1_conf, ST, ST_conf (lists in ``names`` order), counts."""

        doc: dict[str, Any] = {
            "names": list(self.names),
            "S1": self.S1.tolist(),
            "S1_conf": self.S1_conf.tolist(),
            "ST": self.ST.tolist(),
            "ST_conf": self.ST_conf.tolist(),
            "n_base": self.n_base,
            "n_dropped": self.n_dropped,
            "variance": self.variance,
            "selected": list(self.selected),
        }
        if self.S2 is not None and self.S2_conf is not None:
            doc["S2"] = self.S2.tolist()
            doc["S2_conf"] = self.S2_conf.tolist()
        return json_safe(doc)


def screen(
    names: Sequence[str],
    st: NDArray[np.float64],
    threshold: float = ST_THRESHOLD,
    cumulative_share: float = CUMULATIVE_SHARE,
) -> tuple[str, ...]:
    """Parameters worth optimising: ST >= ``threshold``, or needed for ``cumulative_share`` of sum(ST).

    Parameters are ranked by decreasing ST; the smallest leading set whose ST sum reaches
    ``cumulative_share`` of the total is kept, together with any parameter at or above ``threshold``.
    Negative estimates (sampling noise around zero) count as zero. Returned in input order.
    """
    st = np.nan_to_num(np.clip(np.asarray(st, dtype=np.float64), 0.0, None), nan=0.0)
    total = float(st.sum())
    if total <= 0.0:
        return ()
    order = np.argsort(-st, kind="stable")
    cum = np.cumsum(st[order])
    n_keep = int(np.searchsorted(cum, cumulative_share * total * (1.0 - 1e-12)) + 1)
    keep = set(order[:n_keep].tolist()) | {i for i, v in enumerate(st) if v >= threshold}
    return tuple(n for i, n in enumerate(names) if i in keep)


def sobol_unit_design(k: int, n: int, seed: SeedLike = 0, calc_second_order: bool = False) -> NDArray[np.float64]:
    """SALib's Saltelli/Sobol' design in the unit cube: N (k + 2) rows (2N (k + 1) with second order).

    Rows come in groups per base row j: A_j, A_B^1_j, ..., A_B^k_j, [B_A^i_j ...,] B_j.
    """
    problem = {"num_vars": k, "names": [f"x{i}" for i in range(k)], "bounds": [[0.0, 1.0]] * k}
    with warnings.catch_warnings():
        # SALib warns about power-of-two conditions we already enforce.
        warnings.simplefilter("ignore")
        return np.asarray(
            sobol_sample.sample(problem, n, calc_second_order=calc_second_order, scramble=True, seed=seed),
            dtype=np.float64,
        )


def _evaluate(
    model: VectorModel, X: NDArray[np.float64], chunk: int, progress: Progress | None, stage: str
) -> NDArray[np.float64]:
    outs: list[NDArray[np.float64]] = []
    for start in range(0, len(X), chunk):
        y = np.asarray(model(X[start : start + chunk]), dtype=np.float64)
        if y.shape[0] != len(X[start : start + chunk]):
            raise ValueError(f"model returned {y.shape[0]} rows for {len(X[start : start + chunk])} inputs")
        outs.append(y.reshape(len(y), -1))
        if progress is not None:
            progress(min(1.0, (start + chunk) / len(X)), stage)
    return np.concatenate(outs, axis=0)


def _indices_one(
    output: str,
    names: tuple[str, ...],
    y: NDArray[np.float64],
    k: int,
    conf_level: float,
    num_resamples: int,
    seed: int,
    second_order: bool = False,
) -> SobolIndices:
    step = 2 * k + 2 if second_order else k + 2
    groups = y.reshape(-1, step)
    ok = np.all(np.isfinite(groups), axis=1)
    n_base, n_dropped = int(ok.sum()), int((~ok).sum())
    kept = groups[ok]
    nan_k = np.full(k, np.nan)
    nan_kk = np.full((k, k), np.nan) if second_order else None
    if n_base < 2:
        return SobolIndices(output, names, nan_k, nan_k, nan_k, nan_k, n_base, n_dropped, math.nan, (), nan_kk, nan_kk)
    ab = np.concatenate([kept[:, 0], kept[:, -1]])
    variance = float(np.var(ab))
    if not variance > 0.0:
        # A constant output has no variance to apportion: every parameter explains none of it.
        zero = np.zeros(k)
        zero_kk = np.zeros((k, k)) if second_order else None
        return SobolIndices(output, names, zero, zero, zero, zero, n_base, n_dropped, variance, (), zero_kk, zero_kk)
    problem = {"num_vars": k, "names": list(names), "bounds": [[0.0, 1.0]] * k}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = sobol_analyze.analyze(
            problem,
            kept.reshape(-1),
            calc_second_order=second_order,
            num_resamples=num_resamples,
            conf_level=conf_level,
            seed=seed,
        )
    return SobolIndices(
        output=output,
        names=names,
        S1=np.asarray(res["S1"], dtype=np.float64),
        S1_conf=np.asarray(res["S1_conf"], dtype=np.float64),
        ST=np.asarray(res["ST"], dtype=np.float64),
        ST_conf=np.asarray(res["ST_conf"], dtype=np.float64),
        n_base=n_base,
        n_dropped=n_dropped,
        variance=variance,
        S2=np.asarray(res["S2"], dtype=np.float64) if second_order else None,
        S2_conf=np.asarray(res["S2_conf"], dtype=np.float64) if second_order else None,
    )


def sobol_analysis(
    model: VectorModel,
    specs: Sequence[UncertainSpec],
    n: int,
    seed: int = 0,
    output_names: Sequence[str] | None = None,
    *,
    conf_level: float = 0.95,
    num_resamples: int = 200,
    chunk: int = 4096,
    threshold: float = ST_THRESHOLD,
    cumulative_share: float = CUMULATIVE_SHARE,
    progress: Progress | None = None,
    second_order: bool = False,
) -> dict[str, SobolIndices]:
    """Sobol' S1 and ST of a vectorised model whose inputs follow ``specs``' marginals.

    Parameters
    ----------
    model : callable
        ``model(X)`` with X of shape (m, k) in the inputs' own units returns (m,) or (m, n_outputs);
        NaN marks a failed evaluation. Called once per chunk of ``chunk`` rows.
    specs : sequence of UncertainSpec
        Marginal distribution of each input (truncated Gaussian or uniform), in column order.
    n : int
        Base sample count N, a power of two; the model runs N (k + 2) times, 2N (k + 1) with
        ``second_order``.
    seed : int
        Seeds the scrambled Sobol' design and the bootstrap; same seed, same indices.
    output_names : sequence of str, optional
        Names of the model's output columns (default ``y0``, ``y1``, ...).
    conf_level, num_resamples : float, int
        Bootstrap confidence level and number of resamples for ``S1_conf`` and ``ST_conf``.
    second_order : bool
        Also estimate the pairwise indices S2 (off by default: it nearly doubles the runs).

    Returns
    -------
    dict of str to SobolIndices
        One entry per output column, each screened with :func:`screen`.
    """
    n = check_power_of_two(n, "n")
    specs = tuple(specs)
    k = len(specs)
    names = tuple(s.name for s in specs)
    unit = sobol_unit_design(k, n, seed, calc_second_order=second_order)
    X = unit_to_deviation(specs, unit)
    Y = _evaluate(model, X, chunk, progress, "sobol: evaluate")
    cols = [f"y{i}" for i in range(Y.shape[1])] if output_names is None else list(output_names)
    if len(cols) != Y.shape[1]:
        raise ValueError(f"model gave {Y.shape[1]} outputs but {len(cols)} names")
    out: dict[str, SobolIndices] = {}
    for j, name in enumerate(cols):
        idx = _indices_one(name, names, Y[:, j], k, conf_level, num_resamples, seed, second_order)
        out[name] = _with_selection(idx, threshold, cumulative_share)
    if progress is not None:
        progress(1.0, "sobol: indices")
    return out


def _with_selection(idx: SobolIndices, threshold: float, share: float) -> SobolIndices:
    sel = screen(idx.names, idx.ST, threshold, share) if np.all(np.isfinite(idx.ST)) else ()
    return SobolIndices(**{**idx.__dict__, "selected": sel})


@dataclass(frozen=True)
class SobolResult:
    """Sobol' analysis of a case.

    Attributes
    ----------
    names : tuple of str
        Parameters analysed, in case order.
    n_base : int
        Base sample count N (power of two).
    n_simulations : int
        Simulations run: N (k + 2) + 1, or 2N (k + 1) + 1 with second order (the + 1 is the nominal).
    n_failed : int
        Simulations that failed (their groups are dropped in every output).
    altitudes_m : tuple of float
        Altitudes whose east/north displacements were analysed (the ground altitude included).
    indices : dict of str to SobolIndices
        Per output: ``landing_distance_m`` then ``east_m@H`` and ``north_m@H`` per altitude H.
    selected : tuple of str
        Parameters the tube should optimise: those kept by the screening of any output (the
        landing distance, or an east/north displacement at any analysed altitude), in case order.
    seed : int
    rule : dict
        The screening rule used (threshold and cumulative share).
    """

    names: tuple[str, ...]
    n_base: int
    n_simulations: int
    n_failed: int
    altitudes_m: tuple[float, ...]
    indices: dict[str, SobolIndices]
    selected: tuple[str, ...]
    seed: int
    rule: dict[str, Any] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        """The ``sobol.json`` document: ``outputs[name]`` with names/S1/S1_conf/ST/ST_conf, ``selected``."""
        return json_safe(
            {
                "method": "sobol (SALib, Saltelli design, Saltelli 2010 S1 / Jansen ST estimators)",
                "second_order": any(idx.S2 is not None for idx in self.indices.values()),
                "names": list(self.names),
                "n_base": self.n_base,
                "n_simulations": self.n_simulations,
                "n_failed": self.n_failed,
                "seed": self.seed,
                "altitudes_m": list(self.altitudes_m),
                "screening": {**self.rule, "outputs": "any (union of the per-output selections)"},
                "selected": list(self.selected),
                "outputs": {name: idx.to_json() for name, idx in self.indices.items()},
            }
        )


def _union_selected(names: tuple[str, ...], indices: dict[str, SobolIndices]) -> tuple[str, ...]:
    # The tube bounds positions at every altitude, not only the landing distance: a parameter that
    # matters right after deployment (e.g. the flight path angle) must stay even if it fades out.
    keep = {n for idx in indices.values() for n in idx.selected}
    return tuple(n for n in names if n in keep)


def output_name(kind: str, altitude_m: float) -> str:
    """Name of an east/north displacement output at an altitude, e.g. ``east_m@5000``."""
    return f"{kind}_m@{altitude_m:g}"


def run_sobol(
    case: DescentModel,
    n: int,
    altitudes_m: Sequence[float] | None = None,
    seed: int = 0,
    progress: Progress | None = None,
    *,
    parameters: Sequence[str] | None = None,
    budget: int | None = None,
    threshold: float = ST_THRESHOLD,
    cumulative_share: float = CUMULATIVE_SHARE,
    chunk: int | None = None,
    second_order: bool = False,
) -> SobolResult:
    """Sobol' indices of the case's landing distance and east/north displacements (paper section 3).

    Parameters
    ----------
    case : Case or any descent model
        ``case.uncertainty`` gives the parameters and their distributions; simulated through its
        ``simulate_batch``.
    n : int
        Base sample count N, a power of two; N (k + 2) + 1 simulations are run.
    altitudes_m : sequence of float, optional
        Altitudes (m above sea level) for the east/north outputs; the ground altitude is always added.
    seed : int
        Same seed, same indices.
    progress : callable, optional
        ``progress(fraction, stage)``.
    parameters : sequence of str, optional
        Analyse only these parameters (others stay nominal); default all of ``case.uncertainty``.
    budget : int, optional
        Maximum number of sampled simulations; N (k + 2) above it raises (the nominal run is extra).
    threshold, cumulative_share : float
        Screening rule, see :func:`screen`.
    chunk : int, optional
        Rows per ``simulate_batch`` call (default about N (k + 2) / 20, at least 256).
    second_order : bool
        Also estimate S2 (2N (k + 1) + 1 simulations instead of N (k + 2) + 1).

    Raises
    ------
    SamplingError
        Field ``n`` (not a power of two, over budget), ``parameters[i]`` (unknown name),
        ``uncertainty[i].half_width`` (negative) or ``altitudes_m``.
    """
    all_specs = as_specs(case.uncertainty)
    cols = select_parameters(all_specs, parameters)
    specs = tuple(all_specs[c] for c in cols)
    k_all, k = len(all_specs), len(specs)
    per_base = 2 * k + 2 if second_order else k + 2
    n = check_power_of_two(n, "n", budget, per_base)
    alts = resolve_altitudes(case, altitudes_m, [s.name for s in specs])
    nominal = case.simulate_batch(np.zeros((1, k_all)), list(alts))
    if bool(np.asarray(nominal.failed)[0]):
        raise SamplingError("case", "the nominal simulation (u = 0) failed")
    nom_e = np.asarray(nominal.east_m, dtype=np.float64)[0]
    nom_n = np.asarray(nominal.north_m, dtype=np.float64)[0]
    n_failed = 0

    def model(X: NDArray[np.float64]) -> NDArray[np.float64]:
        nonlocal n_failed
        U = np.zeros((len(X), k_all))
        U[:, cols] = X
        res = case.simulate_batch(U, list(alts))
        failed = np.asarray(res.failed, dtype=bool)
        n_failed += int(failed.sum())
        de = np.asarray(res.east_m, dtype=np.float64) - nom_e
        dn = np.asarray(res.north_m, dtype=np.float64) - nom_n
        de[failed] = np.nan
        dn[failed] = np.nan
        dist = np.hypot(de[:, -1], dn[:, -1])
        out = np.empty((len(X), 1 + 2 * len(alts)))
        out[:, 0] = dist
        out[:, 1::2] = de
        out[:, 2::2] = dn
        return out

    out_names = [LANDING_OUTPUT]
    for h in alts:
        out_names += [output_name("east", h), output_name("north", h)]
    indices = sobol_analysis(
        model,
        specs,
        n,
        seed,
        out_names,
        # About 20 progress updates, yet rows enough per call to keep the numba threads busy.
        chunk=chunk if chunk is not None else max(256, math.ceil(n * per_base / 20)),
        threshold=threshold,
        cumulative_share=cumulative_share,
        progress=progress,
        second_order=second_order,
    )
    return SobolResult(
        names=tuple(s.name for s in specs),
        n_base=n,
        n_simulations=n * per_base + 1,
        n_failed=n_failed,
        altitudes_m=alts,
        indices=indices,
        selected=_union_selected(tuple(s.name for s in specs), indices),
        seed=seed,
        rule={"st_threshold": threshold, "cumulative_share": cumulative_share},
    )
