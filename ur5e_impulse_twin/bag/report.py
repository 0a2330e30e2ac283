"""The analysis report: a folder of SVG charts and one ``index.html`` that shows them with the tables.

Figures after the paper: M* and I* against feed per spindle speed (Figs. 12-13), the
eq-24 objective for several beta with the optimum marked (Figs. 14-15), predicted
against measured impulse per chip window over time for the validation runs (Figs.
17-18), the quantitative comparison (Fig. 19), and every run's chip impulses with
its engagement phases. They are written as SVG by ``svgplot`` (vector charts, ~2 ms
each; matplotlib took four times the analysis for them). The "Sensor noise" section
shows a sweep made by ``ur5e-twin noise-sweep`` when one is given
(``bag/noise_section.py``, a matplotlib PNG, as the demo's live-runs figure); the
report never runs one.
"""

from __future__ import annotations

import html
import math
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from ..core.errors import OutputError
from ..core.noise_sweep import SweepSet
from ..svgplot import BLUE, RED, TAB10, VIRIDIS, Axes, Figure
from .analyze import Analysis, Group, RunResult, Validation

PHASE_COLORS = {"approach": "#ebebeb", "entry": "#fde0c5", "full": "#d4f0d4", "exit": "#fde0c5", "retract": "#ebebeb"}


def _shade_phases(ax: Axes, phases: Mapping[str, tuple[float, float]], t0: float) -> None:
    for name, (a, b) in phases.items():
        ax.vspan(a - t0, b - t0, color=PHASE_COLORS[name])


def _trends_figure(task: str, groups: list[Group], path: Path) -> Path:
    fig = Figure(1100, 440)
    axes = fig.grid(1, 2, left=80, right=20, top=40, bottom=55, wspace=95)
    for c, g in enumerate(groups):
        color = TAB10[c % 10]
        for ax, key, std, trend in (
            (axes[0], "effective_mass", "effective_mass_std", g.mass_trend),
            (axes[1], "effective_inertia", "effective_inertia_std", g.inertia_trend),
        ):
            for r in g.runs:
                est = r.estimate
                if est is None:
                    continue
                marker = "o" if r.facts.get("robot") == "rigid" else "^"
                # the estimate's marker (10 px) larger than the truth's cross on it, so both show where they agree
                feed, value, error = est.feed_rate * 1000, getattr(est, key), getattr(est, std)
                ax.errorbar([feed], [value], [error], marker=marker, size=10.0, color=color)
                if r.truth is not None:
                    ax.markers([float(r.facts["feed_rate"]) * 1000], [r.truth[key]], marker="x", color="#000", size=6)
            if trend is not None:
                feeds = [r.estimate.feed_rate for r in g.runs if r.estimate]
                f = np.linspace(min(feeds), max(feeds), 50)
                ax.plot(f * 1000, trend(f), color=color, width=1.4, label=f"{g.key.rpm:g} rpm")
    for ax, key, unit in ((axes[0], "M*", "kg"), (axes[1], "I*", "kg m^2")):
        values = np.concatenate(ax.y_values()) if ax.y_values() else np.zeros(0)
        values = values[np.isfinite(values) & (values > 0)]
        if values.size and values.max() / values.min() > 20.0:
            ax.yscale = "log"  # spindle speeds an order of magnitude apart: one linear axis hides the lower
        ax.xlabel = "feed rate [mm/s]"
        ax.ylabel = f"{key} [{unit}]"
        ax.legend_entry("calibration run (rigid)", "#666", marker="o")
        ax.legend_entry("validation run (UR5e)", "#666", marker="^")
        ax.legend_entry("ground truth", "#000", marker="x")
        ax.legend_loc = "best"
    axes[0].title = f"{task}: effective mass against feed"
    axes[1].title = f"{task}: effective inertia against feed"
    return fig.save(path)


def _validation_figure(v: Validation, run: RunResult, path: Path) -> Path:
    fig = Figure(900, 600)
    est = run.estimate
    assert est is not None
    t0 = est.phases["approach"][0]
    d = v.to_dict()
    fig.title = (
        f"{v.run}: feed {v.feed * 1000:.3g} mm/s; mean |error| {d['linear']['mean_abs_error']:.3g} N s, "
        f"{d['angular']['mean_abs_error']:.3g} N m s"
    )
    axes = fig.grid(2, 1, left=85, right=20, top=40, bottom=50, hspace=25)
    span = (min(a for a, _ in est.phases.values()) - t0, max(b for _, b in est.phases.values()) - t0)
    for ax, meas, pred, label, unit in (
        (axes[0], v.measured_linear, v.predicted_linear, "linear impulse", "N s"),
        (axes[1], v.measured_angular, v.predicted_angular, "angular impulse", "N m s"),
    ):
        _shade_phases(ax, est.phases, t0)
        ax.markers(v.time, meas, marker=".", size=2.5, color=BLUE, label="measured (per chip window)")
        ax.plot(v.time, pred, color=RED, width=1.6, label="predicted, eq 23 with the live robot term")
        ax.ylabel = f"{label} [{unit}]"
        ax.xlim = span
    axes[0].legend_loc = "lower center"
    axes[1].xlabel = "time [s]"
    return fig.save(path)


def _comparison_figure(validations: list[Validation], path: Path) -> Path:
    fig = Figure(1100, 460)
    axes = fig.grid(1, 2, left=80, right=20, top=40, bottom=95, wspace=95)
    names = [v.run.replace("val_", "").replace("_1200rpm", "") for v in validations]
    x = np.arange(len(names), dtype=float)
    for ax, kind, unit in ((axes[0], "linear", "N s"), (axes[1], "angular", "N m s")):
        dd = [v.to_dict()[kind] for v in validations]
        # Points, not bars: the runs' impulses are orders of magnitude apart (drilling, milling), so the axis is
        # logarithmic, and a bar's length on a log axis depends on where the axis happens to start.
        predicted = np.array([d["mean_predicted"] for d in dd], dtype=float)
        measured = np.array([d["mean_measured"] for d in dd], dtype=float)
        ax.vsegments(x, np.minimum(predicted, measured), np.maximum(predicted, measured), color="#999")
        ax.markers(x, predicted, marker="o", size=8, color=RED, label="predicted (eq 23)")
        ax.markers(x, measured, marker="s", size=8, color=BLUE, fill=False, label="measured")
        for i, d in enumerate(dd):
            ax.text(x[i], max(d["mean_predicted"], d["mean_measured"]), f"|e| {d['mean_abs_error']:.2g}", dy=-8, size=8)
        ax.xticks = ([float(k) for k in x], names, 20.0)
        ax.xlim = (-0.6, len(names) - 0.4)
        ax.yscale = "log"
        ax.grid = "y"
        ax.ylabel = f"{kind} impulse per chip [{unit}]"
        ax.title = f"{kind} impulse: predicted vs measured (full engagement)"
        ax.legend_loc = "best"
    return fig.save(path)


def _objective_figure(curves: Mapping[float, Mapping[str, Any]], path: Path, title: str, tested: list[float]) -> Path:
    """O(f) for several beta (Figs. 14-15), as ``plots.plot_objective`` draws it for ``optimize --png``."""
    fig = Figure(820, 520)
    ax = fig.add_axes(80, 40, 715, 420, title=title, xlabel="feed rate [mm/s]", ylabel="objective O [-]")
    ax.legend_loc = "best"
    betas = sorted(curves)
    for k, beta in enumerate(betas):
        c = curves[beta]
        color = VIRIDIS[round(k * (len(VIRIDIS) - 1) / max(len(betas) - 1, 1))]
        f = np.asarray(c["feeds"], dtype=float) * 1000.0
        first = beta == betas[0]
        ax.plot(f, c["objective"], color=color, label=f"beta = {beta:g}")
        opt = (c["optimal_feed"] * 1000.0, c["optimal_objective"])
        ax.markers([opt[0]], [opt[1]], marker="o", size=11, color=RED, fill=False, z=5)
        ax.text(opt[0], opt[1], f"{c['optimal_feed'] * 1000:.3g} mm/s", dx=24, dy=-9, size=9)
        paper = c.get("paper_optimum")
        if paper:
            tf = np.asarray(paper["tested_feeds"], dtype=float) * 1000.0
            ax.markers(tf, paper["tested_objective"], marker="s", size=6, color=color, fill=False)
            ax.markers([paper["feed"] * 1000.0], [paper["objective"]], marker="s", size=8, color=RED, z=6)
        fmax = c.get("feasible_max_feed")
        if fmax is not None and fmax < float(np.max(c["feeds"])) - 1e-15:
            ax.vline(fmax * 1000.0, color="crimson", width=0.8, dash="5 3")
        if first:
            ax.legend_entry("continuous optimum", RED, marker="o", fill=False)
            if paper:
                ax.legend_entry("paper's optimum (lowest O of the tested feeds)", RED, marker="s")
    for ft in tested:
        ax.vline(ft * 1000.0, color="#ccc", width=0.6)
    return fig.save(path)


DISPLAY_POINTS = 1500
"""Points drawn per line at most: a 3.6 cm panel shows no more (every k-th window beyond)."""


def _runs_figure(runs: list[RunResult], path: Path) -> Path:
    ok = [r for r in runs if r.estimate is not None]
    cols = 4
    rows = max(1, math.ceil(len(ok) / cols))
    fig = Figure(1400, 230 * rows + 90, font_size=10)
    fig.title = "Chip-window linear impulse of every run; shading: approach / entry / full / exit / retract"
    axes = fig.grid(rows, cols, left=75, right=15, top=50, bottom=55, wspace=70, hspace=45)
    fig.text(fig.width / 2, fig.height - 12, "time [s] from the approach")
    fig.text(16, fig.height / 2, "F_hat per chip [N s]", rotate=90)
    del fig.axes[len(ok) :]
    for ax, r in zip(axes, ok, strict=False):
        est = r.estimate
        assert est is not None
        t0 = est.phases["approach"][0]
        _shade_phases(ax, est.phases, t0)
        w = est.windows
        step = max(1, math.ceil(w.start.size / DISPLAY_POINTS))
        ax.markers((0.5 * (w.start + w.end) - t0)[::step], w.linear_impulse[::step], marker=".", size=2.2, color=BLUE)
        ax.title = r.name
    return fig.save(path)


def _table(headers: list[str], rows: list[list[str]]) -> str:
    head = "".join(f"<th>{html.escape(h)}</th>" for h in headers)
    body = "".join("<tr>" + "".join(f"<td>{c}</td>" for c in row) + "</tr>" for row in rows)
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def _g(x: Any, fmt: str = "{:.4g}") -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "–"
    return fmt.format(x)


def write_report(
    analysis: Analysis,
    out_dir: str | os.PathLike[str],
    live_runs: Mapping[str, Any] | None = None,
    noise_sweep: SweepSet | None = None,
    noise_sweep_source: str = "",
) -> Path:
    """Write the PNGs and ``index.html`` into ``out_dir``; return the page's path.

    ``live_runs``: the demo's live runs (``bag/live_runs.py``), shown in a section of their own;
    ``noise_sweep``: a sweep (``core/noise_sweep.py``, read from ``noise_sweep_source``) for the
    "Sensor noise" section, which without one says how to make it.
    """
    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"cannot create the report folder {out}: {exc.strerror or exc}") from None
    images: list[tuple[str, str]] = []
    by_task: dict[str, list[Group]] = {}
    for g in analysis.groups:
        by_task.setdefault(g.key.task, []).append(g)
    for task, groups in sorted(by_task.items()):
        p = _trends_figure(task, groups, out / f"trends_{task}.svg")
        images.append((p.name, f"{task}: M* and I* against feed (paper Figs. 12-13)"))
    for g in analysis.groups:
        if not g.optimizations:
            continue
        curves = {b: o.to_dict() for b, o in g.optimizations.items()}
        tested = [r.estimate.feed_rate for r in g.calibration if r.estimate]
        name = f"objective_{g.key.task}_{g.key.rpm:.0f}rpm.svg"
        p = _objective_figure(curves, out / name, f"{g.label}: objective O(f), eq 24", tested)
        images.append(
            (
                p.name,
                f"{g.label}: O(f) for several beta (Figs. 14-15); red circle: the continuous optimum, "
                "red square: the paper's (the lowest O of the tested feeds)",
            )
        )
    runs_by_name = {r.name: r for r in analysis.runs}
    validations = [v for g in analysis.groups for v in g.validations]
    for v in validations:
        p = _validation_figure(v, runs_by_name[v.run], out / f"validation_{v.run}.svg")
        images.append((p.name, f"{v.run}: predicted vs measured impulse (Figs. 17-18)"))
    if validations:
        p = _comparison_figure(validations, out / "comparison.svg")
        images.append((p.name, "Quantitative comparison, predicted vs measured (Fig. 19)"))
    p = _runs_figure(list(analysis.runs), out / "runs.svg")
    images.append((p.name, "Every run: chip-window impulse and engagement phases"))

    d = analysis.to_dict()
    run_rows = []
    for r in d["runs"]:
        err = r.get("error_vs_truth") or {}
        run_rows.append(
            [
                html.escape(r["name"]),
                html.escape(str(r["task"])),
                _g(r["rpm"], "{:g}"),
                html.escape(str(r["robot"])),
                _g(r.get("feed") and r["feed"] * 1000, "{:.4g}"),
                _g(r.get("chip_windows"), "{}"),
                _g(r.get("linear_impulse")),
                _g(r.get("angular_impulse")),
                f"{_g(r.get('effective_mass'))} ± {_g(r.get('effective_mass_std'), '{:.2g}')}",
                f"{_g(r.get('effective_inertia'))} ± {_g(r.get('effective_inertia_std'), '{:.2g}')}",
                _g(err.get("effective_mass") and 100 * err["effective_mass"], "{:+.2f} %"),
                _g(err.get("effective_inertia") and 100 * err["effective_inertia"], "{:+.2f} %"),
                html.escape(r["error"] or "; ".join(r.get("notes", []))),
            ]
        )
    group_rows = []
    for g in d["groups"]:
        mt, it = g["mass_trend"], g["inertia_trend"]
        group_rows.append(
            [
                html.escape(f"{g['task']} {g['material']} {g['rpm']:g} rpm"),
                str(len(g["calibration_runs"])),
                "–" if mt is None else f"{mt['intercept']:.4g} + {mt['slope']:.4g} f",
                "–" if it is None else f"{it['intercept']:.4g} + {it['slope']:.4g} f",
                _g(g["recommended_feed"] and g["recommended_feed"] * 1000, "{:.4g}"),
                _g(g["recommended_feed_truth"] and g["recommended_feed_truth"] * 1000, "{:.4g}"),
                _g(g["recommended_feed_error"] and 100 * g["recommended_feed_error"], "{:+.2f} %"),
                html.escape("; ".join(g["notes"])),
            ]
        )
    val_rows = [
        [
            html.escape(v["run"]),
            _g(v["feed"] * 1000),
            str(v["windows"]),
            _g(v["linear"]["mean_predicted"]),
            _g(v["linear"]["mean_measured"]),
            _g(v["linear"]["mean_abs_error"], "{:.3g}"),
            _g(v["linear"]["rms_error"], "{:.3g}"),
            _g(v["angular"]["mean_abs_error"], "{:.3g}"),
        ]
        for g in d["groups"]
        for v in g["validations"]
    ]
    live_html = ""
    if live_runs is not None:  # the demo's live runs (bag/live_runs.py)
        from .live_runs import live_runs_section

        live_html, live_images = live_runs_section(live_runs, out, _table)
        images = [*live_images, *images]
    from .noise_section import noise_section

    noise_html = noise_section(noise_sweep, out, _table, noise_sweep_source)
    figures = "".join(
        f'<figure><img src="{html.escape(n)}" alt="{html.escape(c)}"><figcaption>{html.escape(c)}</figcaption></figure>'
        for n, c in images
    )
    page = f"""<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>ur5e_impulse_twin analysis</title>
<style>body{{font-family:sans-serif;margin:2em;max-width:1300px}}table{{border-collapse:collapse;font-size:13px;
margin:1em 0}}td,th{{border:1px solid #ccc;padding:3px 7px;text-align:right}}th{{background:#eee}}
td:first-child{{text-align:left}}img{{max-width:100%;border:1px solid #ddd}}figure{{margin:1.5em 0}}</style>
</head><body>
<h1>Machining runs: effective mass, effective inertia, optimal feed</h1>
<p>{len(d["runs"])} bags, {d["messages"]} messages, {d["duration"]:.1f} s of data analysed in
{d["wall_time"]:.2f} s ({_g(d["real_time_factor"], "{:.0f}")}&times; real time). SI units; feeds in mm/s in the
tables. M*, I* are robot-compensated (eq 23 inverted with the live robot term); &plusmn; is one standard error
from the spread of the chip windows.</p>
<h2>Runs</h2>
{
        _table(
            [
                "run",
                "task",
                "rpm",
                "robot",
                "feed [mm/s]",
                "chip windows",
                "F_hat [N s]",
                "T_hat [N m s]",
                "M* [kg]",
                "I* [kg m^2]",
                "M* error",
                "I* error",
                "notes",
            ],
            run_rows,
        )
    }
<h2>Groups: trends and recommended feed (beta = 1)</h2>
{
        _table(
            [
                "group",
                "calibration runs",
                "M*(f) [kg]",
                "I*(f) [kg m^2]",
                "recommended [mm/s]",
                "from ground truth [mm/s]",
                "difference",
                "notes",
            ],
            group_rows,
        )
    }
<h2>Validation: predicted vs measured impulse per chip (full engagement)</h2>
{
        _table(
            [
                "run",
                "feed [mm/s]",
                "windows",
                "predicted F_hat [N s]",
                "measured F_hat [N s]",
                "mean |error| [N s]",
                "rms error [N s]",
                "angular mean |error| [N m s]",
            ],
            val_rows,
        )
    }
{live_html}
{noise_html}
<h2>Figures</h2>
{figures}
</body></html>
"""
    index = out / "index.html"
    try:
        index.write_text(page, encoding="utf-8")
    except OSError as exc:
        raise OutputError(f"cannot write {index}: {exc.strerror or exc}") from None
    return index
