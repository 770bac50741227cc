"""PNG figures of the uncertainty results: Sobol' bars (paper Figure 4), ST map, Monte Carlo clouds.

matplotlib is imported inside each function, and figures are built on ``matplotlib.figure.Figure``
(Agg canvas) rather than pyplot, so importing the engine never loads a GUI backend and plotting is
safe in worker threads.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from app.engine.montecarlo import MonteCarloResult
    from app.engine.sensitivity import SobolIndices, SobolResult

__all__ = ["plot_montecarlo", "plot_sobol_bars", "plot_sobol_map"]


def _figure(width_in: float, height_in: float) -> Any:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width_in, height_in), dpi=120, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def plot_sobol_bars(
    indices: SobolIndices,
    path: str | Path,
    title: str | None = None,
    selected: Sequence[str] | None = None,
) -> Path:
    """Grouped bars of S1 and ST per parameter with their confidence intervals; returns the path.

    ``selected`` (default: this output's own screening) is marked with a star.
    """
    marked = set(indices.selected if selected is None else selected)
    names = list(indices.names)
    x = np.arange(len(names))
    fig = _figure(max(6.0, 0.8 * len(names) + 2.0), 4.2)
    ax = fig.add_subplot()
    w = 0.38
    ax.bar(x - w / 2, indices.S1, w, yerr=indices.S1_conf, capsize=3, label="first order S1", color="#4c72b0")
    ax.bar(x + w / 2, indices.ST, w, yerr=indices.ST_conf, capsize=3, label="total ST", color="#dd8452")
    for i, name in enumerate(names):
        if name in marked:
            ax.annotate("*", (x[i] + w / 2, max(indices.ST[i], 0.0)), ha="center", va="bottom", fontsize=14)
    ax.set_xticks(x, names, rotation=35, ha="right")
    ax.set_ylabel("Sobol' index")
    ax.axhline(0.0, color="black", lw=0.6)
    ax.set_title(title or f"Sobol' indices of {indices.output} (N = {indices.n_base}; * = selected)")
    ax.legend()
    out = Path(path)
    fig.savefig(out)
    return out


def plot_sobol_map(result: SobolResult, path: str | Path) -> Path:
    """Heat map of ST for every output (rows) and parameter (columns); returns the path."""
    outputs = list(result.indices)
    st = np.array([result.indices[o].ST for o in outputs], dtype=np.float64)
    fig = _figure(max(6.0, 0.8 * len(result.names) + 2.5), max(3.0, 0.35 * len(outputs) + 1.8))
    ax = fig.add_subplot()
    im = ax.imshow(np.clip(st, 0.0, 1.0), vmin=0.0, vmax=1.0, cmap="viridis", aspect="auto")
    ax.set_xticks(np.arange(len(result.names)), list(result.names), rotation=35, ha="right")
    ax.set_yticks(np.arange(len(outputs)), outputs)
    for (i, j), v in np.ndenumerate(st):
        if np.isfinite(v):
            colour = "white" if v < 0.6 else "black"
            ax.text(j, i, f"{v:.2f}", ha="center", va="center", fontsize=7, color=colour)
    fig.colorbar(im, ax=ax, label="total index ST")
    ax.set_title(f"Total Sobol' indices per output (N = {result.n_base})")
    out = Path(path)
    fig.savefig(out)
    return out


def plot_montecarlo(result: MonteCarloResult, path: str | Path) -> Path:
    """One panel per altitude: cloud, convex and concave hulls, 50/95/99.73 % ellipses (km)."""
    clouds = result.clouds
    ncol = min(3, len(clouds))
    nrow = int(np.ceil(len(clouds) / ncol))
    fig = _figure(4.2 * ncol, 4.0 * nrow)
    for i, c in enumerate(clouds):
        ax = fig.add_subplot(nrow, ncol, i + 1)
        s = c.stats
        ax.scatter(c.east_m / 1e3, c.north_m / 1e3, s=2, alpha=0.35, color="#4c72b0", label="runs")
        if len(s.convex_hull_m):
            ax.plot(*(s.convex_hull_m.T / 1e3), color="black", lw=1.0, label="convex hull")
        if len(s.concave_hull_m):
            ax.plot(*(s.concave_hull_m.T / 1e3), color="#55a868", lw=1.0, label="concave hull")
        for e, style in zip(s.ellipses, (":", "--", "-"), strict=False):
            label = f"{100 * e.probability:g} %"
            ax.plot(*(e.ring_m.T / 1e3), color="#c44e52", ls=style, lw=1.0, label=label)
        ax.plot(c.nominal_east_m / 1e3, c.nominal_north_m / 1e3, "k+", ms=10, label="nominal")
        what = "landing" if c is clouds[-1] else "crossing"
        ax.set_title(f"{c.altitude_m:g} m ({what}), {s.n_points} pts, CEP {s.cep_m:.0f} m", fontsize=9)
        ax.set_xlabel("east (km)")
        ax.set_ylabel("north (km)")
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(alpha=0.3)
        if i == 0:
            ax.legend(fontsize=7, loc="best")
    fig.suptitle(f"Monte Carlo target shooting, N = {result.n}, failed {result.n_failed}")
    out = Path(path)
    fig.savefig(out)
    return out
