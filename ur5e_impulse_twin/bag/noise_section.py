"""The report's "Sensor noise" section: a noise sweep made by ``ur5e-twin noise-sweep``, or how to make one.

A full sweep (8 levels from 0.1 to 5 N, both sensor profiles, both tasks, 4 seeds: 128
synthesized and estimated runs) takes about half a minute a core, several times what the
analysis of the bundled bags does, so the report never runs it: ``analyze --report DIR
--noise-sweep FILE`` draws the figure of a sweep file (one figure, well under a second)
with the breakdown table, and without a file the section is one line saying how to make it.
"""

from __future__ import annotations

import html
from collections.abc import Callable
from pathlib import Path

from ..core.noise_sweep import SweepSet

NOISE_FIGURE = "noise_sweep.png"
HOW_TO = (
    "No noise sweep given: make one with <code>ur5e-twin noise-sweep --out DIR</code> (about half a minute a core) "
    "and pass <code>--noise-sweep DIR/noise_sweep.json</code> to <code>analyze --report</code>."
)


def _n(x: float | None, highest: float) -> str:
    return f"none up to {highest:g} N" if x is None else f"{x:g} N"


def noise_section(
    sweep: SweepSet | None, out: Path, table: Callable[[list[str], list[list[str]]], str], source: str = ""
) -> str:
    """The section's HTML (and its figure, written into ``out``); ``table`` is the report's table maker."""
    if sweep is None:
        return f"<h2>Sensor noise</h2>\n<p>{HOW_TO}</p>\n"
    from ..plots import plot_noise_sweep  # matplotlib, loaded only when a sweep is shown

    figure = plot_noise_sweep(sweep.sweeps, out / NOISE_FIGURE, tolerance=sweep.tolerance)
    rows = []
    for s in sweep.sweeps:
        b = s.breakdown(sweep.tolerance)
        highest = max(p.noise for p in s.points)
        limit = b["estimate"]
        below = [p.noise for p in s.points if limit is None or p.noise < limit]
        usable = f"{max(below):g} N" if below else "–"
        rows.append(
            [
                html.escape(s.task),
                html.escape(s.profile),
                f"{s.nominal_noise:g}",
                html.escape(_n(b["mass"], highest)),
                html.escape(_n(b["inertia"], highest)),
                html.escape(usable),
            ]
        )
    cost = ""
    if sweep.wall_time == sweep.wall_time:  # not nan
        cost = f" The sweep took {sweep.wall_time:.1f} s ({sweep.runs_per_second:.2g} runs/s, {sweep.jobs} processes)."
    caption = (
        "Median |relative error| (solid) and median reported standard error (dashed) of M* and I* against the "
        "force-noise std, per task and sensor profile; bottom: share of estimated runs with the truth within "
        "+-2 reported SE. Dash-dot: breakdown point; dotted: the profile's nominal noise; grey: UR's published "
        "+-3.5 N precision of the e-series wrist sensor."
    )
    name = html.escape(source) if source else "a sweep file"
    return f"""<h2>Sensor noise</h2>
<p>From {name}: {sweep.runs} seeded runs ({len(sweep.seeds)} per level) synthesized with each profile's force noise
set to each level (torque noise scaled with it, every other effect of the profile kept) and estimated. M* or I*
breaks down at the lowest noise where fewer than half the runs determine it (the estimator's verdict) or its
median error exceeds {100 * sweep.tolerance:g} %.{cost}</p>
{
        table(
            [
                "task",
                "profile",
                "nominal noise [N]",
                "M* breakdown",
                "I* breakdown",
                "highest level below breakdown",
            ],
            rows,
        )
    }
<figure><img src="{html.escape(figure.name)}" alt="noise sweep"><figcaption>{html.escape(caption)}</figcaption></figure>
"""
