"""Small, fast SVG charts for the analysis report: lines, markers, error bars, shaded spans, log axes.

The report draws a dozen two-dimensional charts of a few thousand points; matplotlib spent ~1.3 s
of Python on their artists, ticks and text layout, four times the analysis itself. These charts
are written as SVG text directly (a few ms each), vector figures a browser shows sharp at any
zoom. Coordinates are pixels of the SVG's own viewport; data are mapped per axes (linear or
log10), non-finite values (and values <= 0 on a log axis) are left out, not drawn as zero.
Round ticks and the paths of lines, bars and markers are in ``svgmarks``. matplotlib stays the
library of the other figures (3-D ellipsoids, workspace maps, colour maps).
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike

from .core.errors import OutputError
from .svgmarks import (
    Array,
    bars_path,
    dash_attribute,
    esc,
    line_path,
    log_ticks,
    markers_path,
    nice_ticks,
    num,
    tick_label,
)

Mapper = Callable[[Array], Array]
"""Data values to pixel coordinates along one axis."""
Draw = Callable[[Mapper, Mapper], str]
"""One drawn thing: SVG text from the x and y mappers."""

# matplotlib's tab10, so the report's colours read as before
BLUE, ORANGE, GREEN, RED, PURPLE = "#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd"
BROWN, PINK, GREY, OLIVE, CYAN = "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22", "#17becf"
TAB10 = (BLUE, ORANGE, GREEN, RED, PURPLE, BROWN, PINK, GREY, OLIVE, CYAN)
VIRIDIS = ("#471164", "#3e4a89", "#2c728e", "#20928c", "#28ae80", "#5ec962", "#addc30", "#e3e418")
"""viridis from 0.05 to 0.9 in eight steps (the objective curves' colours)."""

FONT = "DejaVu Sans, Helvetica, Arial, sans-serif"
_CHAR_WIDTH = 0.56  # mean glyph width / font size of the sans fonts above, for legend boxes and margins


@dataclass
class _Legend:
    label: str
    color: str
    marker: str | None = None
    line: bool = False
    dash: str | None = None
    fill: bool = True


@dataclass
class Axes:
    """One panel: a pixel box of its figure, data limits, what is drawn in it, and its labels.

    ``left``/``top``/``width``/``height``: the plotting area in the figure's pixels;
    ``xscale``/``yscale``: "linear" or "log"; ``xlim``/``ylim``: fixed data limits (else the
    data's, with 5 % room); ``xticks``: (positions, labels, rotation in degrees) instead of
    round numbers; ``grid``: "both", "x", "y" or "" ; ``legend_loc``: None (no legend),
    "best" (the spot covering the fewest drawn points) or "upper|lower left|center|right".
    """

    left: float
    top: float
    width: float
    height: float
    clip_id: str
    title: str = ""
    xlabel: str = ""
    ylabel: str = ""
    xscale: str = "linear"
    yscale: str = "linear"
    xlim: tuple[float, float] | None = None
    ylim: tuple[float, float] | None = None
    xticks: tuple[list[float], list[str], float] | None = None
    grid: str = "both"
    font_size: float = 11.0
    legend_loc: str | None = None
    _items: list[tuple[int, Draw]] = field(default_factory=list)
    _span_x: list[float] = field(default_factory=list)
    _lines: list[tuple[Array, Array]] = field(default_factory=list)
    _rules: list[tuple[float, int]] = field(default_factory=list)
    _xs: list[Array] = field(default_factory=list)
    _ys: list[Array] = field(default_factory=list)
    _legend: list[_Legend] = field(default_factory=list)

    # ------------------------------------------------------------------ adding data

    def _data(self, x: ArrayLike, y: ArrayLike) -> tuple[Array, Array]:
        xa = np.asarray(x, dtype=float).reshape(-1)
        ya = np.asarray(y, dtype=float).reshape(-1)
        if xa.size != ya.size:
            raise ValueError(f"x has {xa.size} values, y {ya.size}")
        self._xs.append(xa)
        self._ys.append(ya)
        return xa, ya

    def plot(
        self,
        x: ArrayLike,
        y: ArrayLike,
        *,
        color: str = BLUE,
        width: float = 1.5,
        dash: str | None = None,
        label: str = "",
    ) -> None:
        """A line through the points (broken where a value is missing)."""
        xa, ya = self._data(x, y)
        self._lines.append((xa, ya))
        self._items.append((2, lambda px, py: line_path(px(xa), py(ya), color, width, dash)))
        if label:
            self._legend.append(_Legend(label, color, line=True, dash=dash))

    def markers(
        self,
        x: ArrayLike,
        y: ArrayLike,
        *,
        marker: str = "o",
        size: float = 6.0,
        color: str = BLUE,
        fill: bool = True,
        label: str = "",
        z: int = 2,
    ) -> None:
        """A marker at each point: ``o`` circle, ``s`` square, ``^`` triangle, ``x`` cross, ``.`` dot.

        Drawn in call order with lines and bars; a higher ``z`` puts them on top of everything.
        """
        if marker not in "os^x.":
            raise ValueError(f"unknown marker {marker!r}")
        xa, ya = self._data(x, y)
        self._items.append((z, lambda px, py: markers_path(px(xa), py(ya), marker, size, color, fill)))
        if label:
            self._legend.append(_Legend(label, color, marker=marker, fill=fill))

    def errorbar(
        self, x: ArrayLike, y: ArrayLike, yerr: ArrayLike, *, marker: str = "o", size: float = 6.0, color: str = BLUE
    ) -> None:
        """Markers with vertical bars of +- yerr (and caps)."""
        xa = np.asarray(x, dtype=float).reshape(-1)
        ya = np.asarray(y, dtype=float).reshape(-1)
        ea = np.abs(np.broadcast_to(np.asarray(yerr, dtype=float), ya.shape))
        lo, hi = ya - ea, ya + ea
        self._data(np.concatenate([xa, xa]), np.concatenate([lo, hi]))
        self._items.append((2, lambda px, py: bars_path(px(xa), py(lo), py(hi), color, 4.0, 1.2)))
        self.markers(xa, ya, marker=marker, size=size, color=color)

    def vsegments(self, x: ArrayLike, y0: ArrayLike, y1: ArrayLike, *, color: str = GREY, width: float = 1.0) -> None:
        """Vertical segments from y0 to y1 at each x."""
        xa = np.asarray(x, dtype=float).reshape(-1)
        a = np.asarray(y0, dtype=float).reshape(-1)
        b = np.asarray(y1, dtype=float).reshape(-1)
        self._data(np.concatenate([xa, xa]), np.concatenate([a, b]))
        self._items.append((1, lambda px, py: bars_path(px(xa), py(a), py(b), color, 0.0, width)))

    def vspan(self, x0: float, x1: float, *, color: str) -> None:
        """A shaded band over the whole height between x0 and x1."""
        a, b = float(x0), float(x1)
        self._span_x += [a, b]

        def draw(px: Mapper, py: Mapper) -> str:
            xa, xb = px(np.asarray([a, b])).tolist()
            if not (math.isfinite(xa) and math.isfinite(xb)):
                return ""
            return (
                f'<rect x="{num(xa)}" y="{num(self.top)}" width="{num(max(xb - xa, 0.0))}" '
                f'height="{num(self.height)}" fill="{color}"/>'
            )

        self._items.append((0, draw))

    def vline(
        self, x: float, *, color: str = GREY, width: float = 1.0, dash: str | None = None, label: str = ""
    ) -> None:
        """A vertical line over the whole height (not counted in the limits)."""
        self._rule(x, 0, color, width, dash, label)

    def hline(
        self, y: float, *, color: str = GREY, width: float = 1.0, dash: str | None = None, label: str = ""
    ) -> None:
        """A horizontal line over the whole width (counted in the y limits, so it shows)."""
        self._rule(y, 1, color, width, dash, label)

    def _rule(self, at: float, axis: int, color: str, width: float, dash: str | None, label: str) -> None:
        value = np.asarray([float(at)])
        if label:
            self._legend.append(_Legend(label, color, line=True, dash=dash))
        self._rules.append((float(at), axis))

        def draw(px: Mapper, py: Mapper) -> str:
            p = float((px if axis == 0 else py)(value)[0])
            if not math.isfinite(p):
                return ""
            dash_attr = dash_attribute(dash)
            d = (
                f"M{num(p)} {num(self.top)}v{num(self.height)}"
                if axis == 0
                else f"M{num(self.left)} {num(p)}h{num(self.width)}"
            )
            return f'<path d="{d}" stroke="{color}" stroke-width="{width}"{dash_attr}/>'

        self._items.append((1, draw))

    def text(self, x: float, y: float, s: str, *, dx: float = 0.0, dy: float = -4.0, size: float = 9.0) -> None:
        """Text centred above the data point (x, y), shifted by (dx, dy) pixels."""
        xa, ya = np.asarray([float(x)]), np.asarray([float(y)])

        def draw(px: Mapper, py: Mapper) -> str:
            p, q = float(px(xa)[0]), float(py(ya)[0])
            if not (math.isfinite(p) and math.isfinite(q)):
                return ""
            return f'<text x="{num(p + dx)}" y="{num(q + dy)}" text-anchor="middle" font-size="{size}">{esc(s)}</text>'

        self._items.append((4, draw))

    def y_values(self) -> list[Array]:
        """The y values of everything drawn so far (for choosing the scale)."""
        return list(self._ys)

    def legend_entry(self, label: str, color: str, *, marker: str | None = None, fill: bool = True) -> None:
        """A legend line for something not drawn here (a symbol's meaning)."""
        self._legend.append(_Legend(label, color, marker=marker, fill=fill))

    # ------------------------------------------------------------------ limits and mapping

    def _limits(self, axis: int) -> tuple[float, float]:
        fixed = self.xlim if axis == 0 else self.ylim
        log = (self.xscale if axis == 0 else self.yscale) == "log"
        if (
            fixed is not None
            and math.isfinite(fixed[1] - fixed[0])
            and fixed[1] > fixed[0]
            and (fixed[0] > 0 or not log)
        ):
            return fixed  # (limits that cannot be drawn, as a span of one value or <= 0 on a log axis, give the data's)
        # what is drawn: the data, the shaded spans (x), the horizontal rules (y)
        extra = self._span_x if axis == 0 else [at for at, along in self._rules if along == 1]
        values = np.concatenate([*(self._xs if axis == 0 else self._ys), np.asarray(extra, dtype=float)])
        ok = values[np.isfinite(values) & (values > 0.0)] if log else values[np.isfinite(values)]
        if ok.size == 0:
            return (1.0, 10.0) if log else (0.0, 1.0)
        lo, hi = float(ok.min()), float(ok.max())
        if log:
            a, b = math.log10(lo), math.log10(hi)
            if b - a < 1e-12:
                a, b = a - 0.5, b + 0.5
            pad = 0.05 * (b - a)
            return 10.0 ** (a - pad), 10.0 ** (b + pad)
        if hi - lo < 1e-300:
            d = abs(lo) * 0.1 or 1.0
            lo, hi = lo - d, hi + d
        pad = 0.05 * (hi - lo)
        return lo - pad, hi + pad

    # ------------------------------------------------------------------ drawing

    def svg(self) -> list[str]:
        """The panel's SVG elements."""
        xlim, ylim = self._limits(0), self._limits(1)
        xlog, ylog = self.xscale == "log", self.yscale == "log"
        x0, x1 = (math.log10(xlim[0]), math.log10(xlim[1])) if xlog else xlim
        y0, y1 = (math.log10(ylim[0]), math.log10(ylim[1])) if ylog else ylim
        sx = self.width / (x1 - x0)
        sy = self.height / (y1 - y0)
        left, top, bottom = self.left, self.top, self.top + self.height

        def px(v: Array) -> Array:
            with np.errstate(divide="ignore", invalid="ignore"):
                return left + ((np.log10(v) if xlog else v) - x0) * sx

        def py(v: Array) -> Array:
            with np.errstate(divide="ignore", invalid="ignore"):
                return bottom - ((np.log10(v) if ylog else v) - y0) * sy

        out = [
            f'<clipPath id="{self.clip_id}"><rect x="{num(left)}" y="{num(top)}" width="{num(self.width)}" '
            f'height="{num(self.height)}"/></clipPath>'
        ]
        xt = self.xticks[0] if self.xticks else (log_ticks if xlog else nice_ticks)(*xlim)
        yt = (log_ticks if ylog else nice_ticks)(*ylim)
        grid = []
        if self.grid in ("both", "x"):
            grid += [f"M{num(float(p))} {num(top)}V{num(bottom)}" for p in px(np.asarray(xt, dtype=float))]
        if self.grid in ("both", "y"):
            grid += [f"M{num(left)} {num(float(p))}H{num(left + self.width)}" for p in py(np.asarray(yt, dtype=float))]
        items = sorted(self._items, key=lambda item: item[0])  # stable: in call order within a layer
        spans = [draw(px, py) for z, draw in items if z == 0]
        rest = [draw(px, py) for z, draw in items if z != 0]
        out.append(f'<g clip-path="url(#{self.clip_id})">')
        out.extend(spans)
        if grid:
            out.append(f'<path d="{"".join(grid)}" stroke="#000" stroke-opacity="0.12" stroke-width="1" fill="none"/>')
        out.extend(rest)
        out.append("</g>")
        out.append(
            f'<rect x="{num(left)}" y="{num(top)}" width="{num(self.width)}" height="{num(self.height)}" '
            'fill="none" stroke="#333" stroke-width="1"/>'
        )
        out.extend(self._tick_marks(xt, yt, px, py))
        fs = self.font_size
        if self.title:
            out.append(
                f'<text x="{num(left + self.width / 2)}" y="{num(top - 0.6 * fs)}" text-anchor="middle" '
                f'font-size="{num(fs * 1.05)}">{esc(self.title)}</text>'
            )
        if self.xlabel:
            out.append(
                f'<text x="{num(left + self.width / 2)}" y="{num(bottom + 2.6 * fs + self._xtick_drop())}" '
                f'text-anchor="middle" font-size="{num(fs)}">{esc(self.xlabel)}</text>'
            )
        if self.ylabel:
            w = max((len(tick_label(v)) for v in yt), default=1) * _CHAR_WIDTH * 0.9 * fs
            x = left - w - 1.2 * fs
            ymid = top + self.height / 2
            out.append(
                f'<text transform="translate({num(x)} {num(ymid)}) rotate(-90)" text-anchor="middle" '
                f'font-size="{num(fs)}">{esc(self.ylabel)}</text>'
            )
        if self._legend and self.legend_loc:
            out.extend(self._legend_box(*self._occupied(px, py)))
        return out

    def _occupied(self, px: Mapper, py: Mapper) -> tuple[Array, Array]:
        """Pixel points of what is drawn, for the legend to keep off: every point, lines every few pixels."""
        xs = [px(x) for x in self._xs]
        ys = [py(y) for y in self._ys]
        for x, y in self._lines:  # a line's course between its points
            a, b = px(x), py(y)
            ok = np.isfinite(a) & np.isfinite(b)
            a, b = a[ok], b[ok]
            if a.size > 1:
                steps = np.ceil(np.hypot(np.diff(a), np.diff(b)) / 6.0).astype(int) + 1
                t = np.concatenate([k + np.arange(n) / n for k, n in enumerate(steps.tolist())])
                xs.append(np.interp(t, np.arange(a.size), a))
                ys.append(np.interp(t, np.arange(b.size), b))
        along = np.linspace(0.0, 1.0, 60)
        for at, axis in self._rules:
            if axis == 0:
                xs.append(np.full(60, px(np.asarray([at]))[0]))
                ys.append(self.top + along * self.height)
            else:
                xs.append(self.left + along * self.width)
                ys.append(np.full(60, py(np.asarray([at]))[0]))
        if not xs:
            return np.zeros(0), np.zeros(0)
        x, y = np.concatenate(xs), np.concatenate(ys)
        ok = np.isfinite(x) & np.isfinite(y)
        return x[ok], y[ok]

    def _xtick_drop(self) -> float:
        if self.xticks and self.xticks[2]:
            longest = max((len(s) for s in self.xticks[1]), default=0)
            return longest * _CHAR_WIDTH * 0.9 * self.font_size * math.sin(math.radians(self.xticks[2]))
        return 0.0

    def _tick_marks(self, xt: Sequence[float], yt: Sequence[float], px: Mapper, py: Mapper) -> list[str]:
        fs = 0.9 * self.font_size
        bottom = self.top + self.height
        xs = px(np.asarray(xt, dtype=float))
        ys = py(np.asarray(yt, dtype=float))
        labels = self.xticks[1] if self.xticks else [tick_label(v) for v in xt]
        rot = self.xticks[2] if self.xticks else 0.0
        marks = "".join(f"M{num(float(x))} {num(bottom)}v4" for x in xs)
        marks += "".join(f"M{num(self.left)} {num(float(y))}h-4" for y in ys)
        out = [f'<path d="{marks}" stroke="#333" stroke-width="1"/>']
        for x, s in zip(xs, labels, strict=True):
            y = bottom + 5 + fs
            if rot:
                out.append(
                    f'<text transform="translate({num(float(x))} {num(y - fs * 0.3)}) rotate({-rot:g})" '
                    f'text-anchor="end" font-size="{num(fs)}">{esc(s)}</text>'
                )
            else:
                out.append(
                    f'<text x="{num(float(x))}" y="{num(y)}" text-anchor="middle" font-size="{num(fs)}">{esc(s)}</text>'
                )
        for y, v in zip(ys, yt, strict=True):
            out.append(
                f'<text x="{num(self.left - 6)}" y="{num(float(y) + 0.35 * fs)}" text-anchor="end" '
                f'font-size="{num(fs)}">{esc(tick_label(v))}</text>'
            )
        return out

    def _legend_box(self, xs: Array, ys: Array) -> list[str]:
        """The legend at ``legend_loc``; "best": the corner or edge centre covering fewest data points."""
        fs = 0.85 * self.font_size
        row = 1.45 * fs
        w = 30 + max(len(e.label) for e in self._legend) * _CHAR_WIDTH * fs
        h = row * len(self._legend) + 6
        spots = {
            f"{v} {u}": (
                {
                    "left": self.left + 6,
                    "center": self.left + (self.width - w) / 2,
                    "right": self.left + self.width - w - 6,
                }[u],
                self.top + 6 if v == "upper" else self.top + self.height - h - 6,
            )
            for v in ("upper", "lower")
            for u in ("right", "left", "center")
        }
        loc = self.legend_loc or "best"
        if loc == "best":

            def covered(spot: tuple[float, float]) -> int:
                a, b = spot
                return int(np.count_nonzero((xs >= a - 4) & (xs <= a + w + 4) & (ys >= b - 4) & (ys <= b + h + 4)))

            loc = min(spots, key=lambda k: covered(spots[k]))  # first of the fewest: upper right before the rest
        x, y = spots[loc]
        out = [
            f'<rect x="{num(x)}" y="{num(y)}" width="{num(w)}" height="{num(h)}" fill="#fff" fill-opacity="0.85" '
            'stroke="#ccc" rx="3"/>'
        ]
        for k, e in enumerate(self._legend):
            cy = y + 3 + row * (k + 0.5)
            if e.line:
                dash_attr = dash_attribute(e.dash)
                out.append(f'<path d="M{num(x + 5)} {num(cy)}h18" stroke="{e.color}" stroke-width="1.8"{dash_attr}/>')
            if e.marker:
                out.append(markers_path(np.asarray([x + 14]), np.asarray([cy]), e.marker, 6.0, e.color, e.fill))
            out.append(f'<text x="{num(x + 27)}" y="{num(cy + 0.35 * fs)}" font-size="{num(fs)}">{esc(e.label)}</text>')
        return out


class Figure:
    """A chart of one or more panels at a fixed pixel size; :meth:`save` writes the SVG."""

    def __init__(self, width: float, height: float, *, title: str = "", font_size: float = 11.0) -> None:
        self.width = float(width)
        self.height = float(height)
        self.title = title
        self.font_size = font_size
        self.axes: list[Axes] = []
        self.texts: list[tuple[float, float, str, float, float]] = []

    def add_axes(self, left: float, top: float, width: float, height: float, **kw: object) -> Axes:
        """A panel with its box in pixels from the figure's top left; keywords set its fields."""
        ax = Axes(left, top, width, height, clip_id=f"p{len(self.axes)}", font_size=self.font_size)
        for k, v in kw.items():
            if not hasattr(ax, k) or k.startswith("_"):
                raise TypeError(f"Axes has no setting {k!r}")
            setattr(ax, k, v)
        self.axes.append(ax)
        return ax

    def grid(
        self,
        rows: int,
        cols: int,
        *,
        left: float = 70.0,
        right: float = 20.0,
        top: float = 40.0,
        bottom: float = 55.0,
        wspace: float = 70.0,
        hspace: float = 60.0,
        **kw: object,
    ) -> list[Axes]:
        """rows x cols panels in row order, with margins and gaps in pixels."""
        w = (self.width - left - right - wspace * (cols - 1)) / cols
        h = (self.height - top - bottom - hspace * (rows - 1)) / rows
        return [
            self.add_axes(left + c * (w + wspace), top + r * (h + hspace), w, h, **kw)
            for r in range(rows)
            for c in range(cols)
        ]

    def text(self, x: float, y: float, s: str, *, size: float | None = None, rotate: float = 0.0) -> None:
        """Text centred at pixel (x, y) of the figure (titles and labels shared by panels)."""
        self.texts.append((x, y, s, size or self.font_size, rotate))

    def svg(self) -> str:
        """The whole SVG document."""
        parts = [
            f'<svg xmlns="http://www.w3.org/2000/svg" width="{num(self.width)}" height="{num(self.height)}" '
            f'viewBox="0 0 {num(self.width)} {num(self.height)}" font-family="{FONT}" fill="#222">',
            f'<rect width="{num(self.width)}" height="{num(self.height)}" fill="#fff"/>',
        ]
        if self.title:
            parts.append(
                f'<text x="{num(self.width / 2)}" y="{num(1.6 * self.font_size)}" text-anchor="middle" '
                f'font-size="{num(1.15 * self.font_size)}">{esc(self.title)}</text>'
            )
        for x, y, s, size, rot in self.texts:
            transform = f' transform="rotate({-rot:g} {num(x)} {num(y)})"' if rot else ""
            parts.append(
                f'<text x="{num(x)}" y="{num(y)}" text-anchor="middle" '
                f'font-size="{num(size)}"{transform}>{esc(s)}</text>'
            )
        for ax in self.axes:
            parts.extend(ax.svg())
        parts.append("</svg>\n")
        return "\n".join(parts)

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write the SVG at exactly ``path`` (parent folders created); OutputError if impossible."""
        out = Path(path)
        try:
            out.parent.mkdir(parents=True, exist_ok=True)
            out.write_text(self.svg(), encoding="utf-8")
        except OSError as exc:
            raise OutputError(f"cannot write the SVG {out}: {exc.strerror or exc}") from None
        return out
