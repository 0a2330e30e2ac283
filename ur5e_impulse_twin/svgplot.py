"""Small, fast SVG charts for the analysis report: lines, markers, error bars, shaded spans, log axes.

The report draws a dozen two-dimensional charts of a few thousand points; matplotlib spent ~1.3 s
of Python on their artists, ticks and text layout, four times the analysis itself. These charts
are written as SVG text directly (a few ms each), vector figures a browser shows sharp at any
zoom. Coordinates are pixels of the SVG's own viewport; data are mapped per axes (linear or
log10), non-finite values (and values <= 0 on a log axis) are left out, not drawn as zero.
matplotlib stays the library of the other figures (3-D ellipsoids, workspace maps, colour maps).
"""

from __future__ import annotations

import html
import math
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .core.errors import OutputError

Array = NDArray[np.float64]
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


def _num(v: float) -> str:
    return f"{v:.1f}".rstrip("0").rstrip(".") if abs(v) < 1e6 else f"{v:.0f}"


def _esc(text: str) -> str:
    return html.escape(text, quote=True)


def nice_ticks(lo: float, hi: float, target: int = 6) -> list[float]:
    """Round tick values (1, 2, 2.5, 5 x 10^k steps) inside [lo, hi], at most ``target`` intervals apart."""
    if not (math.isfinite(lo) and math.isfinite(hi)) or hi <= lo:
        return [lo] if math.isfinite(lo) else []
    raw = (hi - lo) / max(target, 1)
    mag = 10.0 ** math.floor(math.log10(raw))
    step = next(m * mag for m in (1.0, 2.0, 2.5, 5.0, 10.0) if m * mag >= raw)
    first = math.ceil(lo / step - 1e-9)
    last = math.floor(hi / step + 1e-9)
    return [k * step for k in range(first, last + 1)]


def log_ticks(lo: float, hi: float) -> list[float]:
    """Decades inside [lo, hi] (both > 0); 2 and 5 times them as well when fewer than three decades show."""
    if not (lo > 0.0 and hi > lo and math.isfinite(hi)):
        return []
    a, b = math.floor(math.log10(lo)), math.ceil(math.log10(hi))
    mult = (1.0,) if b - a > 3 else (1.0, 2.0, 5.0)
    ticks = [m * 10.0**k for k in range(a, b + 1) for m in mult]
    inside = [t for t in ticks if lo * (1 - 1e-9) <= t <= hi * (1 + 1e-9)]
    return inside if len(inside) >= 2 else nice_ticks(lo, hi)


def tick_label(v: float) -> str:
    """A tick value as people write it: 0.25, 1200, 1e-05; no float noise (0.30000000000000004)."""
    if v == 0.0:
        return "0"
    return f"{v:.6g}".replace("e-0", "e-").replace("e+0", "e+")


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
        self._items.append((2, lambda px, py: _line(px(xa), py(ya), color, width, dash)))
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
        self._items.append((z, lambda px, py: _markers(px(xa), py(ya), marker, size, color, fill)))
        if label:
            self._legend.append(_Legend(label, color, marker=marker, fill=fill))

    def errorbar(
        self, x: ArrayLike, y: ArrayLike, yerr: ArrayLike, *, marker: str = "o", size: float = 6.0, color: str = BLUE
    ) -> None:
        """Markers with vertical bars of +- yerr (and caps)."""
        xa = np.asarray(x, dtype=float).reshape(-1)
        ya = np.asarray(y, dtype=float).reshape(-1)
        ea = np.abs(np.broadcast_to(np.asarray(yerr, dtype=float), ya.shape))
        self._data(np.concatenate([xa, xa]), np.concatenate([ya - ea, ya + ea]))
        lo, hi = ya - ea, ya + ea
        self._items.append((2, lambda px, py: _bars(px(xa), py(lo), py(hi), color, 4.0, 1.2)))
        self.markers(xa, ya, marker=marker, size=size, color=color)

    def vsegments(self, x: ArrayLike, y0: ArrayLike, y1: ArrayLike, *, color: str = GREY, width: float = 1.0) -> None:
        """Vertical segments from y0 to y1 at each x."""
        xa = np.asarray(x, dtype=float).reshape(-1)
        a = np.asarray(y0, dtype=float).reshape(-1)
        b = np.asarray(y1, dtype=float).reshape(-1)
        self._data(np.concatenate([xa, xa]), np.concatenate([a, b]))
        self._items.append((1, lambda px, py: _bars(px(xa), py(a), py(b), color, 0.0, width)))

    def vspan(self, x0: float, x1: float, *, color: str) -> None:
        """A shaded band over the whole height between x0 and x1."""
        a, b = float(x0), float(x1)
        self._span_x += [a, b]

        def draw(px: Mapper, py: Mapper) -> str:
            xa, xb = px(np.asarray([a, b])).tolist()
            if not (math.isfinite(xa) and math.isfinite(xb)):
                return ""
            return (
                f'<rect x="{_num(xa)}" y="{_num(self.top)}" width="{_num(max(xb - xa, 0.0))}" '
                f'height="{_num(self.height)}" fill="{color}"/>'
            )

        self._items.append((0, draw))

    def vline(
        self, x: float, *, color: str = GREY, width: float = 1.0, dash: str | None = None, label: str = ""
    ) -> None:
        """A vertical line over the whole height (not counted in the limits)."""
        self._rule(x, 0, color, width, dash)
        if label:
            self._legend.append(_Legend(label, color, line=True, dash=dash))

    def hline(
        self, y: float, *, color: str = GREY, width: float = 1.0, dash: str | None = None, label: str = ""
    ) -> None:
        """A horizontal line over the whole width (counted in the limits, so it shows)."""
        self._ys.append(np.asarray([float(y)]))
        self._xs.append(np.asarray([math.nan]))  # in the y limits only
        self._rule(y, 1, color, width, dash)
        if label:
            self._legend.append(_Legend(label, color, line=True, dash=dash))

    def _rule(self, at: float, axis: int, color: str, width: float, dash: str | None) -> None:
        value = np.asarray([float(at)])
        self._rules.append((float(at), axis))

        def draw(px: Mapper, py: Mapper) -> str:
            p = float((px if axis == 0 else py)(value)[0])
            if not math.isfinite(p):
                return ""
            dash_attr = f' stroke-dasharray="{dash}"' if dash else ""
            d = (
                f"M{_num(p)} {_num(self.top)}v{_num(self.height)}"
                if axis == 0
                else f"M{_num(self.left)} {_num(p)}h{_num(self.width)}"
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
            return (
                f'<text x="{_num(p + dx)}" y="{_num(q + dy)}" text-anchor="middle" font-size="{size}">{_esc(s)}</text>'
            )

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
        values = np.concatenate(self._xs if axis == 0 else self._ys) if self._xs else np.zeros(0)
        if axis == 0:
            values = np.concatenate([values, np.asarray(self._span_x, dtype=float)])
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

    def _mapper(self, axis: int) -> tuple[float, float, bool]:
        lo, hi = self._limits(axis)
        log = (self.xscale if axis == 0 else self.yscale) == "log"
        return (math.log10(lo), math.log10(hi), True) if log else (lo, hi, False)

    # ------------------------------------------------------------------ drawing

    def svg(self) -> list[str]:
        """The panel's SVG elements."""
        x0, x1, xlog = self._mapper(0)
        y0, y1, ylog = self._mapper(1)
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
            f'<clipPath id="{self.clip_id}"><rect x="{_num(left)}" y="{_num(top)}" width="{_num(self.width)}" '
            f'height="{_num(self.height)}"/></clipPath>'
        ]
        xt = self.xticks[0] if self.xticks else (log_ticks if xlog else nice_ticks)(*self._limits(0))
        yt = (log_ticks if ylog else nice_ticks)(*self._limits(1))
        grid = []
        if self.grid in ("both", "x"):
            grid += [f"M{_num(float(p))} {_num(top)}V{_num(bottom)}" for p in px(np.asarray(xt, dtype=float))]
        if self.grid in ("both", "y"):
            grid += [
                f"M{_num(left)} {_num(float(p))}H{_num(left + self.width)}" for p in py(np.asarray(yt, dtype=float))
            ]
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
            f'<rect x="{_num(left)}" y="{_num(top)}" width="{_num(self.width)}" height="{_num(self.height)}" '
            'fill="none" stroke="#333" stroke-width="1"/>'
        )
        out.extend(self._tick_marks(xt, yt, px, py))
        fs = self.font_size
        if self.title:
            out.append(
                f'<text x="{_num(left + self.width / 2)}" y="{_num(top - 0.6 * fs)}" text-anchor="middle" '
                f'font-size="{_num(fs * 1.05)}">{_esc(self.title)}</text>'
            )
        if self.xlabel:
            out.append(
                f'<text x="{_num(left + self.width / 2)}" y="{_num(bottom + 2.6 * fs + self._xtick_drop())}" '
                f'text-anchor="middle" font-size="{_num(fs)}">{_esc(self.xlabel)}</text>'
            )
        if self.ylabel:
            w = max((len(tick_label(v)) for v in yt), default=1) * _CHAR_WIDTH * 0.9 * fs
            x = left - w - 1.2 * fs
            ymid = top + self.height / 2
            out.append(
                f'<text transform="translate({_num(x)} {_num(ymid)}) rotate(-90)" text-anchor="middle" '
                f'font-size="{_num(fs)}">{_esc(self.ylabel)}</text>'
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
        marks = "".join(f"M{_num(float(x))} {_num(bottom)}v4" for x in xs)
        marks += "".join(f"M{_num(self.left)} {_num(float(y))}h-4" for y in ys)
        out = [f'<path d="{marks}" stroke="#333" stroke-width="1"/>']
        for x, s in zip(xs, labels, strict=True):
            y = bottom + 5 + fs
            if rot:
                out.append(
                    f'<text transform="translate({_num(float(x))} {_num(y - fs * 0.3)}) rotate({-rot:g})" '
                    f'text-anchor="end" font-size="{_num(fs)}">{_esc(s)}</text>'
                )
            else:
                out.append(
                    f'<text x="{_num(float(x))}" y="{_num(y)}" text-anchor="middle" '
                    f'font-size="{_num(fs)}">{_esc(s)}</text>'
                )
        for y, v in zip(ys, yt, strict=True):
            out.append(
                f'<text x="{_num(self.left - 6)}" y="{_num(float(y) + 0.35 * fs)}" text-anchor="end" '
                f'font-size="{_num(fs)}">{_esc(tick_label(v))}</text>'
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
            f'<rect x="{_num(x)}" y="{_num(y)}" width="{_num(w)}" height="{_num(h)}" fill="#fff" fill-opacity="0.85" '
            'stroke="#ccc" rx="3"/>'
        ]
        for k, e in enumerate(self._legend):
            cy = y + 3 + row * (k + 0.5)
            if e.line:
                dash_attr = f' stroke-dasharray="{e.dash}"' if e.dash else ""
                out.append(f'<path d="M{_num(x + 5)} {_num(cy)}h18" stroke="{e.color}" stroke-width="1.8"{dash_attr}/>')
            if e.marker:
                out.append(_markers(np.asarray([x + 14]), np.asarray([cy]), e.marker, 6.0, e.color, e.fill))
            out.append(
                f'<text x="{_num(x + 27)}" y="{_num(cy + 0.35 * fs)}" font-size="{_num(fs)}">{_esc(e.label)}</text>'
            )
        return out


def _line(x: Array, y: Array, color: str, width: float, dash: str | None) -> str:
    """A polyline through the pixel points, lifted where a point is missing (not finite)."""
    parts = []
    pen = False
    for xi, yi in zip(x.tolist(), y.tolist(), strict=True):
        good = math.isfinite(xi) and math.isfinite(yi)
        if good:
            parts.append(f"{'L' if pen else 'M'}{_num(xi)} {_num(yi)}")
        pen = good
    dash_attr = f' stroke-dasharray="{dash}"' if dash else ""
    return (
        f'<path d="{"".join(parts)}" stroke="{color}" stroke-width="{width}" fill="none" '
        f'stroke-linejoin="round"{dash_attr}/>'
    )


def _bars(x: Array, lo: Array, hi: Array, color: str, cap: float, width: float) -> str:
    """Vertical segments between pixel heights lo and hi at each x, with caps of half-width ``cap``."""
    ok = np.isfinite(x) & np.isfinite(lo) & np.isfinite(hi)
    d = []
    for xi, a, b in zip(x[ok].tolist(), lo[ok].tolist(), hi[ok].tolist(), strict=True):
        d.append(f"M{_num(xi)} {_num(a)}V{_num(b)}")
        if cap:
            d.append(f"M{_num(xi - cap)} {_num(a)}h{_num(2 * cap)}M{_num(xi - cap)} {_num(b)}h{_num(2 * cap)}")
    return f'<path d="{"".join(d)}" stroke="{color}" stroke-width="{width}" fill="none"/>'


def _markers(px: Array, py: Array, marker: str, size: float, color: str, fill: bool) -> str:
    """One path drawing a marker at each pixel point (points not finite left out)."""
    ok = np.isfinite(px) & np.isfinite(py)
    x, y = px[ok].tolist(), py[ok].tolist()
    if not x:
        return ""
    r = size / 2
    if marker == "." or (marker == "o" and fill):
        # a zero-length stroke with a round cap is a dot of the stroke's width
        d = "".join(f"M{_num(a)} {_num(b)}h0" for a, b in zip(x, y, strict=True))
        width = _num(size if marker == "o" else max(size, 1.5))
        return f'<path d="{d}" stroke="{color}" stroke-width="{width}" stroke-linecap="round"/>'
    if marker == "x":
        d = "".join(
            f"M{_num(a - r)} {_num(b - r)}l{_num(size)} {_num(size)}m{_num(-size)} 0l{_num(size)} {_num(-size)}"
            for a, b in zip(x, y, strict=True)
        )
        return f'<path d="{d}" stroke="{color}" stroke-width="1.5" fill="none"/>'
    if marker == "^":
        d = "".join(
            f"M{_num(a)} {_num(b - r * 1.15)}l{_num(r)} {_num(r * 1.75)}h{_num(-2 * r)}z"
            for a, b in zip(x, y, strict=True)
        )
        paint = f'fill="{color}"' if fill else f'fill="none" stroke="{color}" stroke-width="1.4"'
        return f'<path d="{d}" {paint}/>'
    if marker == "s":
        d = "".join(
            f"M{_num(a - r)} {_num(b - r)}h{_num(size)}v{_num(size)}h{_num(-size)}z" for a, b in zip(x, y, strict=True)
        )
        paint = f'fill="{color}"' if fill else f'fill="none" stroke="{color}" stroke-width="1.4"'
        return f'<path d="{d}" {paint}/>'
    d = "".join(
        f"M{_num(a - r)} {_num(b)}a{_num(r)} {_num(r)} 0 1 0 {_num(size)} 0a{_num(r)} {_num(r)} 0 1 0 {_num(-size)} 0"
        for a, b in zip(x, y, strict=True)
    )
    return f'<path d="{d}" fill="none" stroke="{color}" stroke-width="1.6"/>'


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
            f'<svg xmlns="http://www.w3.org/2000/svg" width="{_num(self.width)}" height="{_num(self.height)}" '
            f'viewBox="0 0 {_num(self.width)} {_num(self.height)}" font-family="{FONT}" fill="#222">',
            f'<rect width="{_num(self.width)}" height="{_num(self.height)}" fill="#fff"/>',
        ]
        if self.title:
            parts.append(
                f'<text x="{_num(self.width / 2)}" y="{_num(1.6 * self.font_size)}" text-anchor="middle" '
                f'font-size="{_num(1.15 * self.font_size)}">{_esc(self.title)}</text>'
            )
        for x, y, s, size, rot in self.texts:
            transform = f' transform="rotate({-rot:g} {_num(x)} {_num(y)})"' if rot else ""
            parts.append(
                f'<text x="{_num(x)}" y="{_num(y)}" text-anchor="middle" '
                f'font-size="{_num(size)}"{transform}>{_esc(s)}</text>'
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
