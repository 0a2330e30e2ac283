"""Figures people would rather look at than read: belted ellipsoids, workspace maps, feed curves.

matplotlib with the Agg backend (no screen needed); every figure has titles, axis
labels with SI units and colour bars. Functions write a PNG and return its path.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
from matplotlib import cm
from matplotlib.colors import Normalize
from matplotlib.ticker import ScalarFormatter

from .core.errors import OutputError
from .core.impulse import BeltedEllipsoid
from .core.workspace import WorkspaceMap


def save_figure(fig: Any, path: str | os.PathLike[str]) -> Path:
    """Write ``fig`` as PNG at exactly ``path`` (parent folders created); OutputError if impossible."""
    out = Path(path)
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(out, format="png", dpi=110, bbox_inches="tight")
    except (OSError, ValueError) as exc:
        raise OutputError(f"cannot write the PNG {out}: {getattr(exc, 'strerror', None) or exc}") from None
    finally:
        plt.close(fig)
    return out


def _belted_panel(ax: Any, fig: Any, ell: BeltedEllipsoid, title: str, unit: str) -> None:
    finite = ell.radii[np.isfinite(ell.radii)]
    clip = float(finite.max()) * 1.05 if finite.size else 1.0
    x, y, z = ell.surface(n_theta=48, n_phi=96, clip=clip)
    r = np.sqrt(x * x + y * y + z * z)
    norm = Normalize(vmin=float(r.min()), vmax=float(r.max()))
    ax.plot_surface(x, y, z, facecolors=cm.viridis(norm(r)), rstride=1, cstride=1, linewidth=0, alpha=0.55, shade=False)
    legend = []
    for k in range(3):
        rk = ell.radii[k] if np.isfinite(ell.radii[k]) else clip
        d = ell.directions[:, k] * rk
        color = ("crimson", "darkorange", "navy")[k]
        ax.plot([-d[0], d[0]], [-d[1], d[1]], [-d[2], d[2]], color=color, lw=2)
        ax.text(d[0], d[1], d[2], f" e{k + 1}", fontsize=8, color=color)
        label = f"{ell.radii[k]:.3g} {unit}" if np.isfinite(ell.radii[k]) else "unbounded (singular)"
        axis = ", ".join(f"{c:+.2f}" for c in ell.directions[:, k])
        legend.append(f"e{k + 1} = ({axis}): {label}")
    ax.text2D(0.0, -0.14, "\n".join(legend), transform=ax.transAxes, fontsize=8, va="top", family="monospace")
    lim = clip
    ax.set_xlim(-lim, lim)
    ax.set_ylim(-lim, lim)
    ax.set_zlim(-lim, lim)
    ax.set_box_aspect((1, 1, 1))
    ax.set_xlabel(f"x [{unit}]")
    ax.set_ylabel(f"y [{unit}]")
    ax.set_zlabel(f"z [{unit}]")
    ax.scatter([0], [0], [0], color="k", s=12)
    ax.set_title(title, fontsize=10)
    sm = cm.ScalarMappable(norm=norm, cmap="viridis")
    fig.colorbar(sm, ax=ax, shrink=0.6, pad=0.1, label=f"impulse along direction [{unit}]")


def plot_belted_ellipsoids(
    linear: BeltedEllipsoid,
    angular: BeltedEllipsoid,
    path: str | os.PathLike[str],
    *,
    q: Sequence[float] | None = None,
    tcp_position: Sequence[float] | None = None,
) -> Path:
    """Linear and angular belted ellipsoids side by side (paper Fig. 8), world axes at the TCP."""
    fig = plt.figure(figsize=(13, 6))
    where = ""
    if tcp_position is not None:
        where = " at TCP (" + ", ".join(f"{v:.3f}" for v in tcp_position) + ") m"
    ax1 = fig.add_subplot(1, 2, 1, projection="3d")
    _belted_panel(ax1, fig, linear, f"Linear impulse belted ellipsoid, |v| = {linear.speed:g} m/s", "N s")
    ax2 = fig.add_subplot(1, 2, 2, projection="3d")
    _belted_panel(ax2, fig, angular, f"Angular impulse belted ellipsoid, |omega| = {angular.speed:g} rad/s", "N m s")
    qtxt = "" if q is None else "q = [" + ", ".join(f"{v:.3f}" for v in q) + "] rad"
    fig.suptitle(f"UR5e belted ellipsoids{where}, environment fixed\n{qtxt}", fontsize=11)
    return save_figure(fig, path)


def _grid_image(wm: WorkspaceMap, values: np.ndarray, z: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    step = wm.grid.xy_step
    axis = np.arange(-wm.grid.radius_max, wm.grid.radius_max + 1e-9, step)
    img = np.full((axis.size, axis.size), np.nan)
    at = np.isclose(wm.z, z)
    ix = np.rint((wm.x[at] + wm.grid.radius_max) / step).astype(int)
    iy = np.rint((wm.y[at] + wm.grid.radius_max) / step).astype(int)
    img[iy, ix] = values[at]
    edges = np.concatenate([axis - step / 2, [axis[-1] + step / 2]])
    return edges, edges, img


def plot_workspace(wm: WorkspaceMap, path: str | os.PathLike[str]) -> Path:
    """Maps per height of linear impulse, angular impulse and manipulability (paper Figs. 9-10)."""
    levels = wm.grid.levels()
    n = levels.size
    fig, axes = plt.subplots(3, n, figsize=(2.6 * n + 1.5, 8.4), squeeze=False, constrained_layout=True)
    v = wm.valid
    rows: list[tuple[str, np.ndarray, str, str]] = [
        ("linear impulse", np.where(v, wm.linear_impulse, np.nan), "N s", "viridis"),
        ("angular impulse", np.where(v, wm.angular_impulse, np.nan), "N m s", "magma"),
        ("manipulability |det J|", np.where(wm.reachable, wm.manipulability, np.nan), "-", "cividis"),
    ]
    feed = "along the tool axis (z)" if wm.task == "drilling" else "along -y"
    for r, (label, values, unit, cmap) in enumerate(rows):
        finite = values[np.isfinite(values)]
        norm = Normalize(vmin=float(finite.min()), vmax=float(finite.max())) if finite.size else Normalize(0, 1)
        mesh = None
        for c, z in enumerate(levels):
            ax = axes[r][c]
            xe, ye, img = _grid_image(wm, values, float(z))
            mesh = ax.pcolormesh(xe, ye, img, cmap=cmap, norm=norm, shading="flat")
            if r == 0:
                rec = wm.recommended & np.isclose(wm.z, z)
                if rec.any():
                    ax.scatter(wm.x[rec], wm.y[rec], s=6, c="white", edgecolors="k", linewidths=0.4)
                ax.set_title(f"z = {z * 1000:.0f} mm", fontsize=9)
            for radius in (wm.grid.radius_min, wm.grid.radius_max):
                t = np.linspace(0, 2 * np.pi, 200)
                ax.plot(radius * np.cos(t), radius * np.sin(t), color="0.5", lw=0.5)
            ax.set_aspect("equal")
            ax.tick_params(labelsize=7)
            if r == 2:
                ax.set_xlabel("x [m]", fontsize=8)
            if c == 0:
                ax.set_ylabel(f"{label}\ny [m]", fontsize=8)
        if mesh is not None:
            bar = fig.colorbar(mesh, ax=list(axes[r]), shrink=0.9, label=f"{label} [{unit}]")
            bar.formatter = ScalarFormatter(useOffset=False)
            bar.update_ticks()
    env = "environment fixed" if not np.isfinite(wm.effective_mass) else f"M* = {wm.effective_mass:g} kg"
    fig.suptitle(
        f"UR5e workspace, {wm.task}: tool pointing down, linear impulse {feed}, "
        f"{wm.feed_rate * 1000:g} mm/s, {wm.rpm:g} rpm, {env}; white dots: recommended region "
        f"(within {wm.tolerance * 100:g} % of the maximum)",
        fontsize=10,
    )
    return save_figure(fig, path)


def plot_objective(
    curves: Mapping[float, Mapping[str, Any]],
    path: str | os.PathLike[str],
    *,
    title: str = "Feed-rate optimisation (eq 24)",
    tested: Sequence[float] | None = None,
) -> Path:
    """Objective O(f) for several beta with the optimum marked (paper Figs. 14-15).

    ``curves`` maps beta to a mapping with keys ``feeds`` [m/s], ``objective``,
    ``optimal_feed`` [m/s], ``optimal_objective`` and optionally ``feasible_max_feed``.
    """
    fig, ax = plt.subplots(figsize=(7.5, 4.8))
    colors = plt.cm.viridis(np.linspace(0.05, 0.9, max(len(curves), 1)))
    for color, (beta, c) in zip(colors, sorted(curves.items()), strict=False):
        f = np.asarray(c["feeds"], dtype=float) * 1000.0
        ax.plot(f, c["objective"], color=color, label=f"beta = {beta:g}")
        ax.plot([c["optimal_feed"] * 1000.0], [c["optimal_objective"]], "o", color="red", markersize=7, zorder=5)
        ax.annotate(
            f"{c['optimal_feed'] * 1000:.3g} mm/s",
            (c["optimal_feed"] * 1000.0, c["optimal_objective"]),
            textcoords="offset points",
            xytext=(4, 6),
            fontsize=8,
        )
        fmax = c.get("feasible_max_feed")
        if fmax is not None and fmax < float(np.max(c["feeds"])) - 1e-15:
            ax.axvline(fmax * 1000.0, color="crimson", ls="--", lw=0.8)
    if tested:
        for ft in tested:
            ax.axvline(ft * 1000.0, color="0.8", lw=0.6, zorder=0)
    ax.set_xlabel("feed rate [mm/s]")
    ax.set_ylabel("objective O [-]")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return save_figure(fig, path)
