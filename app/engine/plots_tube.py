"""Figures of a reachable tube: the 3-D tube (paper Figure 10) and one plan view per altitude (Figure 9).

matplotlib is imported inside the functions with the Agg backend, so importing this module costs
nothing and never needs a display.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from app.engine.reach import TubeResult

__all__ = ["plot_altitude", "plot_tube_3d", "write_plots"]


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_tube_3d(result: TubeResult, path: Path, step_m: float = 250.0) -> Path:
    """The tube in 3-D: the computed rings, interpolated rings every ``step_m`` metres, the nominal path.

    Parameters
    ----------
    result : TubeResult
    path : Path
        PNG file to write.
    step_m : float
        Altitude spacing of the interpolated rings, metres.
    """
    plt = _pyplot()
    tube = result.tube
    lo, hi = tube.altitudes_m[0], tube.altitudes_m[-1]
    fig = plt.figure(figsize=(9, 7.5))
    ax = fig.add_subplot(111, projection="3d")
    if hi > lo:
        for h in np.arange(lo, hi, step_m)[1:]:
            for e, n in _outlines(tube.ring_at(float(h))):
                ax.plot(e / 1e3, n / 1e3, np.full(e.size, h / 1e3), color="tab:blue", alpha=0.25, lw=0.6)
    for ring in tube.rings:
        for e, n in _outlines(ring):
            ax.plot(e / 1e3, n / 1e3, np.full(e.size, ring.altitude_m / 1e3), color="tab:red", lw=1.6)
    ax.plot(
        result.nominal_east_m / 1e3,
        result.nominal_north_m / 1e3,
        result.nominal_altitude_m / 1e3,
        color="k",
        lw=1.2,
        label="nominal trajectory",
    )
    ax.plot([], [], color="tab:red", label=f"reachable boundary ({_method(result)})")
    ax.plot([], [], color="tab:blue", alpha=0.5, label=f"interpolated every {step_m:g} m")
    ax.set_xlabel("east (km)")
    ax.set_ylabel("north (km)")
    ax.set_zlabel("altitude (km)")
    ax.set_title("Reachable tube")
    ax.legend(loc="upper left", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def _outlines(ring: Any) -> list[tuple[Any, Any]]:
    """Closed east/north outlines of a ring: its one loop, or every exterior and hole of a faces region."""
    if hasattr(ring, "polygons_m"):
        return [(r[:, 0], r[:, 1]) for rings in ring.polygons_m() for r in rings]
    return [(np.r_[ring.east_m, ring.east_m[:1]], np.r_[ring.north_m, ring.north_m[:1]])]


def _method(result: TubeResult) -> str:
    return "MOEA/D" if result.settings.method == "moead" else "2-faces of the box"


def plot_altitude(result: TubeResult, altitude_m: float, path: Path) -> Path:
    """Plan view at one job altitude: ring, Monte Carlo cloud, nominal trajectory and O^H.

    Parameters
    ----------
    result : TubeResult
    altitude_m : float
        One of ``result.settings.altitudes_m``.
    path : Path
        PNG file to write.
    """
    plt = _pyplot()
    k = result.settings.altitudes_m.index(altitude_m)
    ring = result.tube.ring_at(altitude_m)
    metric = result.altitude_metrics[k]
    fig, ax = plt.subplots(figsize=(7, 6.5))
    mc_e, mc_n = result.mc_east_m[k], result.mc_north_m[k]
    if len(mc_e):
        ax.scatter(mc_e / 1e3, mc_n / 1e3, s=3, color="tab:blue", alpha=0.5, label=f"Monte Carlo ({len(mc_e)})")
    outlines = _outlines(ring)
    for j, (oe, on) in enumerate(outlines):
        label = f"reachable boundary ({_method(result)})" if j == 0 else None
        ax.plot(oe / 1e3, on / 1e3, color="tab:red", lw=1.5, label=label)
    e, n = np.concatenate([o[0] for o in outlines]), np.concatenate([o[1] for o in outlines])
    ax.plot(result.nominal_east_m / 1e3, result.nominal_north_m / 1e3, color="k", lw=1.0, label="nominal trajectory")
    ax.plot(ring.origin_east_m / 1e3, ring.origin_north_m / 1e3, "k+", ms=10, label="$O^H$ (u = 0)")
    # Frame on the ring and cloud, not on the whole nominal trajectory.
    xs = np.r_[e, mc_e] / 1e3
    ys = np.r_[n, mc_n] / 1e3
    pad = 0.1 * max(np.ptp(xs), np.ptp(ys), 1e-3)
    ax.set_xlim(xs.min() - pad, xs.max() + pad)
    ax.set_ylim(ys.min() - pad, ys.max() + pad)
    ax.set_aspect("equal")
    share = metric.mc_inside_share
    title = f"H = {altitude_m:g} m: ring area {metric.ring_area_m2 / 1e6:.2f} km²"
    if np.isfinite(share):
        title += f", MC inside {100 * share:.2f} %, ring/hull {metric.area_over_mc_hull:.2f}"
    ax.set_title(title, fontsize=10)
    ax.set_xlabel("east (km)")
    ax.set_ylabel("north (km)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def write_plots(result: TubeResult, directory: Path) -> list[Path]:
    """``tube_3d.png`` and ``ring_<H>m.png`` per job altitude into a directory; returns the paths."""
    directory.mkdir(parents=True, exist_ok=True)
    paths = [plot_tube_3d(result, directory / "tube_3d.png")]
    for h in result.settings.altitudes_m:
        paths.append(plot_altitude(result, h, directory / f"ring_{h:g}m.png"))
    return paths
