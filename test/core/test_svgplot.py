"""The report's SVG charts (``svgplot``): ticks, the data-to-pixel mapping, missing values, legends, errors."""

from __future__ import annotations

import math
import re
from pathlib import Path
from xml.etree import ElementTree

import numpy as np
import pytest

from ur5e_impulse_twin.core.errors import OutputError
from ur5e_impulse_twin.svgmarks import log_ticks, nice_ticks, tick_label
from ur5e_impulse_twin.svgplot import Figure

SVG = "{http://www.w3.org/2000/svg}"


def parse(fig: Figure) -> ElementTree.Element:
    return ElementTree.fromstring(fig.svg())


def points_of(path: ElementTree.Element) -> list[tuple[float, float]]:
    """The absolute M / L points of a path's d attribute."""
    return [(float(a), float(b)) for a, b in re.findall(r"[ML](-?[\d.]+) (-?[\d.]+)", path.attrib["d"])]


@pytest.mark.parametrize(
    ("lo", "hi", "expected"),
    [
        (0.0, 1.0, [0.0, 0.2, 0.4, 0.6, 0.8, 1.0]),
        (0.18, 0.72, [0.2, 0.3, 0.4, 0.5, 0.6, 0.7]),
        (-3.0, 7.0, [-2.0, 0.0, 2.0, 4.0, 6.0]),
        (0.0, 1250.0, [0.0, 250.0, 500.0, 750.0, 1000.0, 1250.0]),
    ],
)
def test_nice_ticks_are_round_and_cover_the_range(lo: float, hi: float, expected: list[float]) -> None:
    ticks = nice_ticks(lo, hi)
    assert ticks == pytest.approx(expected)
    assert all(lo - 1e-12 <= t <= hi + 1e-12 for t in ticks)


def test_log_ticks_are_decades_and_their_2_and_5_multiples_on_a_short_axis() -> None:
    assert log_ticks(1e-6, 1e-2) == pytest.approx([1e-6, 1e-5, 1e-4, 1e-3, 1e-2])
    assert log_ticks(0.004, 0.3) == pytest.approx([0.005, 0.01, 0.02, 0.05, 0.1, 0.2])
    assert log_ticks(-1.0, 10.0) == []  # nothing positive to show


def test_tick_labels_have_no_float_noise() -> None:
    assert [tick_label(v) for v in (0.1 + 0.2, 1200.0, 1e-5, 2.5e-6, 0.0)] == ["0.3", "1200", "1e-5", "2.5e-6", "0"]


def test_a_point_lands_where_the_linear_mapping_puts_it() -> None:
    fig = Figure(400, 300)
    ax = fig.add_axes(50, 20, 300, 200, xlim=(0.0, 10.0), ylim=(-1.0, 1.0))
    ax.plot([0.0, 5.0, 10.0], [-1.0, 0.0, 1.0], color="#123456")
    line = next(p for p in parse(fig).iter(f"{SVG}path") if p.attrib.get("stroke") == "#123456")
    assert points_of(line) == [(50.0, 220.0), (200.0, 120.0), (350.0, 20.0)]  # y grows upwards


def test_log_axis_maps_decades_evenly_and_drops_what_it_cannot_show() -> None:
    fig = Figure(400, 300)
    ax = fig.add_axes(0, 0, 300, 300, xlim=(0.0, 1.0), ylim=(1e-3, 1e0), yscale="log")
    ax.plot([0.0, 0.5, 0.75, 1.0], [1e-3, 0.0, math.nan, 1e0], color="#abcdef")
    line = next(p for p in parse(fig).iter(f"{SVG}path") if p.attrib.get("stroke") == "#abcdef")
    # 0 (no logarithm) and nan lift the pen: two separate single-point pieces, at the bottom and the top
    assert re.findall(r"[ML]", line.attrib["d"]) == ["M", "M"]
    assert points_of(line) == [(0.0, 300.0), (300.0, 0.0)]


def test_automatic_limits_contain_every_point_and_error_bar() -> None:
    fig = Figure(500, 400)
    ax = fig.add_axes(60, 30, 400, 300)
    x = np.array([0.2, 0.4, 0.7])
    ax.errorbar(x, [1.0, 2.0, 3.0], [0.5, 0.1, 1.0], color="#0000ff")
    doc = parse(fig)
    bars = next(p for p in doc.iter(f"{SVG}path") if p.attrib.get("stroke") == "#0000ff" and "V" in p.attrib["d"])
    heights = [float(v) for v in re.findall(r"V(-?[\d.]+)", bars.attrib["d"])]
    starts = [b for _, b in points_of(bars)]
    for y in heights + starts:
        assert 30.0 <= y <= 330.0  # inside the panel: the limits hold 3 + 1 and 1 - 0.5


def test_best_legend_avoids_the_data() -> None:
    fig = Figure(400, 300)
    ax = fig.add_axes(40, 20, 340, 260, legend_loc="best")
    x = np.linspace(0.0, 1.0, 200)
    ax.plot(x, x, label="rising line")  # lower left to upper right: both of those corners are taken
    doc = parse(fig)
    box = next(r for r in doc.iter(f"{SVG}rect") if r.attrib.get("stroke") == "#ccc")
    bx, by = float(box.attrib["x"]), float(box.attrib["y"])
    assert bx < 200 and by < 150  # upper left: empty above the diagonal


def test_limits_that_cannot_be_drawn_give_the_data_limits() -> None:
    fig = Figure(300, 300)
    ax = fig.add_axes(0, 0, 300, 300, xlim=(2.0, 2.0), ylim=(0.0, 10.0), yscale="log")
    ax.plot([1.0, 3.0], [1.0, 100.0], color="#00ff00")
    line = next(p for p in parse(fig).iter(f"{SVG}path") if p.attrib.get("stroke") == "#00ff00")
    (x0, y0), (x1, y1) = points_of(line)
    assert 0 < x0 < x1 < 300 and 300 > y0 > y1 > 0  # both points inside, the second up and to the right


@pytest.mark.parametrize("marker", ["s", "^"])
def test_filled_and_hollow_markers_are_painted_so(marker: str) -> None:
    fig = Figure(200, 200)
    ax = fig.add_axes(0, 0, 200, 200, xlim=(0.0, 1.0), ylim=(0.0, 1.0))
    ax.markers([0.5], [0.5], marker=marker, color="#aa0000", fill=True)
    ax.markers([0.5], [0.5], marker=marker, color="#00aa00", fill=False)
    paths = list(parse(fig).iter(f"{SVG}path"))
    filled = next(p for p in paths if p.attrib.get("fill") == "#aa0000")
    hollow = next(p for p in paths if p.attrib.get("stroke") == "#00aa00")
    assert "stroke" not in filled.attrib and hollow.attrib["fill"] == "none"


def test_unknown_marker_and_setting_are_refused() -> None:
    fig = Figure(100, 100)
    with pytest.raises(TypeError, match="no setting 'colour'"):
        fig.add_axes(0, 0, 10, 10, colour="red")
    ax = fig.add_axes(0, 0, 10, 10)
    with pytest.raises(ValueError, match="unknown marker"):
        ax.markers([1.0], [1.0], marker="*")
    with pytest.raises(ValueError, match="x has 2 values, y 1"):
        ax.plot([1.0, 2.0], [1.0])


def test_text_is_escaped_and_the_file_written(tmp_path: Path) -> None:
    fig = Figure(200, 100, title="M* < 5 kg & I* > 0")
    fig.add_axes(30, 20, 150, 60, title="a <b>")
    out = fig.save(tmp_path / "sub" / "chart.svg")
    doc = ElementTree.parse(out).getroot()
    texts = [t.text for t in doc.iter(f"{SVG}text")]
    assert texts[0] == "M* < 5 kg & I* > 0" and "a <b>" in texts  # escaped in the file, the same text read back


def test_an_unwritable_path_is_an_output_error(tmp_path: Path) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("")
    with pytest.raises(OutputError, match="cannot write the SVG"):
        Figure(10, 10).save(blocker / "chart.svg")
