"""What the report's SVG charts are drawn with: round tick values, numbers as SVG text, and the paths
of lines, bars and markers at pixel points (``svgplot`` lays out the panels and maps the data).
"""

from __future__ import annotations

import html
import math

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


def num(v: float) -> str:
    """A pixel coordinate or size as SVG text: a tenth of a pixel at most, no trailing zeros."""
    return f"{v:.1f}".rstrip("0").rstrip(".") if abs(v) < 1e6 else f"{v:.0f}"


def esc(text: str) -> str:
    """Text for an SVG element or attribute."""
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


def dash_attribute(dash: str | None) -> str:
    """The stroke-dasharray attribute of a dashed stroke ("" for a solid one)."""
    return f' stroke-dasharray="{dash}"' if dash else ""


def line_path(x: Array, y: Array, color: str, width: float, dash: str | None) -> str:
    """A polyline through the pixel points, lifted where a point is missing (not finite)."""
    parts = []
    pen = False
    for xi, yi in zip(x.tolist(), y.tolist(), strict=True):
        good = math.isfinite(xi) and math.isfinite(yi)
        if good:
            parts.append(f"{'L' if pen else 'M'}{num(xi)} {num(yi)}")
        pen = good
    dash_attr = dash_attribute(dash)
    return (
        f'<path d="{"".join(parts)}" stroke="{color}" stroke-width="{width}" fill="none" '
        f'stroke-linejoin="round"{dash_attr}/>'
    )


def bars_path(x: Array, lo: Array, hi: Array, color: str, cap: float, width: float) -> str:
    """Vertical segments between pixel heights lo and hi at each x, with caps of half-width ``cap``."""
    ok = np.isfinite(x) & np.isfinite(lo) & np.isfinite(hi)
    d = []
    for xi, a, b in zip(x[ok].tolist(), lo[ok].tolist(), hi[ok].tolist(), strict=True):
        d.append(f"M{num(xi)} {num(a)}V{num(b)}")
        if cap:
            d.append(f"M{num(xi - cap)} {num(a)}h{num(2 * cap)}M{num(xi - cap)} {num(b)}h{num(2 * cap)}")
    return f'<path d="{"".join(d)}" stroke="{color}" stroke-width="{width}" fill="none"/>'


def markers_path(px: Array, py: Array, marker: str, size: float, color: str, fill: bool) -> str:
    """One path drawing a marker at each pixel point (points not finite left out)."""
    ok = np.isfinite(px) & np.isfinite(py)
    x, y = px[ok].tolist(), py[ok].tolist()
    if not x:
        return ""
    r = size / 2
    if marker == "." or (marker == "o" and fill):
        # a zero-length stroke with a round cap is a dot of the stroke's width
        d = "".join(f"M{num(a)} {num(b)}h0" for a, b in zip(x, y, strict=True))
        width = num(size if marker == "o" else max(size, 1.5))
        return f'<path d="{d}" stroke="{color}" stroke-width="{width}" stroke-linecap="round"/>'
    if marker == "x":
        d = "".join(
            f"M{num(a - r)} {num(b - r)}l{num(size)} {num(size)}m{num(-size)} 0l{num(size)} {num(-size)}"
            for a, b in zip(x, y, strict=True)
        )
        return f'<path d="{d}" stroke="{color}" stroke-width="1.5" fill="none"/>'
    if marker == "^":
        d = "".join(
            f"M{num(a)} {num(b - r * 1.15)}l{num(r)} {num(r * 1.75)}h{num(-2 * r)}z" for a, b in zip(x, y, strict=True)
        )
        paint = f'fill="{color}"' if fill else f'fill="none" stroke="{color}" stroke-width="1.4"'
        return f'<path d="{d}" {paint}/>'
    if marker == "s":
        d = "".join(
            f"M{num(a - r)} {num(b - r)}h{num(size)}v{num(size)}h{num(-size)}z" for a, b in zip(x, y, strict=True)
        )
        paint = f'fill="{color}"' if fill else f'fill="none" stroke="{color}" stroke-width="1.4"'
        return f'<path d="{d}" {paint}/>'
    d = "".join(
        f"M{num(a - r)} {num(b)}a{num(r)} {num(r)} 0 1 0 {num(size)} 0a{num(r)} {num(r)} 0 1 0 {num(-size)} 0"
        for a, b in zip(x, y, strict=True)
    )
    return f'<path d="{d}" fill="none" stroke="{color}" stroke-width="1.6"/>'
