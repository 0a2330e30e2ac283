"""The demo's live runs on the report page: its table (one row per run the twin estimated) and its recommendation.

``ur5e-twin demo`` writes what the twin reported run by run into :data:`LIVE_RUNS_FILE`
(JSON: ``rows``, ``recommendations``, ``ground_truth_optimum``, ``final_recommendation``,
``converged_after_run``); :func:`live_runs_section` turns it into the report's section: the
table and a chart (SVG) of the recommended feed over the runs (and M* per run against its ground
truth). Feeds are m/s in the file, mm/s on the page.
"""

from __future__ import annotations

import html
import json
import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from ..core.errors import OutputError
from ..core.jsonable import jsonable
from ..svgplot import BLUE, RED, Figure

LIVE_RUNS_FILE = "live_runs.json"
LIVE_RUNS_FIGURE = "live_recommendation.svg"


def save_live_runs(path: str | os.PathLike[str], result: Mapping[str, Any]) -> Path:
    """Write the demo's rows and recommendations (the keys above) as JSON; non-finite numbers as null."""
    keys = ("rows", "recommendations", "ground_truth_optimum", "final_recommendation", "converged_after_run")
    data = {k: jsonable(result[k]) for k in keys if k in result}
    out = Path(path)
    try:
        out.write_text(json.dumps(data, indent=1, allow_nan=False) + "\n", encoding="utf-8")
    except OSError as exc:
        raise OutputError(f"cannot write {out}: {exc.strerror or exc}") from None
    return out


def load_live_runs(path: str | os.PathLike[str]) -> dict[str, Any] | None:
    """The demo's live runs from ``path``; None if there is no such file or it is not the demo's JSON."""
    try:
        data = json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if not isinstance(data, dict) or not isinstance(data.get("rows"), list):
        return None
    return data


def _num(row: Mapping[str, Any], key: str, scale: float = 1.0, fmt: str = "{:.4g}") -> str:
    value = row.get(key)
    if not isinstance(value, (int, float)) or isinstance(value, bool) or not math.isfinite(value):
        return "–"
    return fmt.format(value * scale)


def _converged_run(data: Mapping[str, Any]) -> int | None:
    """The table's run number from which the recommendation stayed within 2 %.

    The demo counts ``converged_after_run`` over the runs that gave a recommendation; the
    table also lists runs the twin could not estimate.
    """
    k = data.get("converged_after_run")
    rows = [
        r for r in data.get("rows", []) if isinstance(r, dict) and isinstance(r.get("recommended_feed_rate"), float)
    ]
    if not isinstance(k, int) or not 1 <= k <= len(rows):
        return None
    run = rows[k - 1].get("run")
    return run if isinstance(run, int) else None


def _figure(data: Mapping[str, Any], path: Path) -> Path:
    rows = [r for r in data["rows"] if isinstance(r, dict) and isinstance(r.get("recommended_feed_rate"), float)]
    fig = Figure(1100, 420)
    rec, mass = fig.grid(1, 2, left=75, right=20, top=40, bottom=55, wspace=90)
    runs = [int(r.get("run", k + 1)) for k, r in enumerate(rows)]
    feeds = [r["recommended_feed_rate"] * 1000 for r in rows]
    rec.plot(runs, feeds, color=RED, label="twin")
    rec.markers(runs, feeds, marker="o", color=RED)
    truth = data.get("ground_truth_optimum")
    if isinstance(truth, float):
        rec.hline(truth * 1000, color="#000", dash="6 3", label="ground-truth optimum")
    converged = _converged_run(data)
    if converged is not None:
        rec.vline(converged, color="#999", dash="2 3", label=f"within 2 % from run {converged}")
    rec.xlabel, rec.ylabel, rec.title = "run", "recommended feed [mm/s]", "the twin's recommendation after each run"
    est = [r for r in rows if isinstance(r.get("effective_mass"), float)]
    # larger than the truth's cross on it, so both show where they agree
    mass.markers(
        [r["run"] for r in est], [r["effective_mass"] for r in est], marker="^", size=11, color=BLUE, label="twin M*"
    )
    known = [r for r in est if isinstance(r.get("truth_effective_mass"), float)]
    mass.markers(
        [r["run"] for r in known],
        [r["truth_effective_mass"] for r in known],
        marker="x",
        size=6,
        color="#000",
        label="truth",
    )
    mass.xlabel, mass.ylabel, mass.title = "run", "M* [kg]", "effective mass per run"
    last = max([*runs, 1])
    every = max(1, math.ceil(last / 12))
    ticks = [float(k) for k in range(1, last + 1, every)]  # runs are whole numbers
    for ax in (rec, mass):
        ax.xticks = (ticks, [f"{k:g}" for k in ticks], 0.0)
        ax.xlim = (0.5, last + 0.5)
        ax.legend_loc = "best"
    return fig.save(path)


def live_runs_section(data: Mapping[str, Any], out_dir: Path, table: Any) -> tuple[str, Sequence[tuple[str, str]]]:
    """The report's HTML section of the demo's live runs and its figure ``(file name, caption)``.

    ``table(headers, rows)`` renders the rows as the report renders its other tables.
    """
    rows = [r for r in data.get("rows", []) if isinstance(r, dict)]
    body = [
        [
            html.escape(str(r.get("run", ""))),
            html.escape(str(r.get("source", ""))),
            _num(r, "feed_rate", 1000),
            _num(r, "effective_mass"),
            _num(r, "truth_effective_mass"),
            _num(r, "effective_inertia"),
            _num(r, "predicted_linear_impulse"),
            _num(r, "measured_linear_impulse"),
            _num(r, "recommended_feed_rate", 1000),
            "" if "effective_mass" in r else html.escape(str(r.get("message", ""))),
        ]
        for r in rows
    ]
    headers = [
        "run",
        "source",
        "feed [mm/s]",
        "M* [kg]",
        "M* truth [kg]",
        "I* [kg m^2]",
        "predicted F_hat [N s]",
        "measured F_hat [N s]",
        "recommended [mm/s]",
        "notes",
    ]
    final, truth = data.get("final_recommendation"), data.get("ground_truth_optimum")
    summary = ""
    if isinstance(final, float) and isinstance(truth, float) and truth > 0:
        summary = (
            f"<p>The recommendation converged to {final * 1000:.3f} mm/s (within 2 % from run "
            f"{html.escape(str(_converged_run(data)))} on); the ground truth implies "
            f"{truth * 1000:.3f} mm/s ({100 * (final / truth - 1):+.1f} %).</p>"
        )
    images: list[tuple[str, str]] = []
    if any(isinstance(r.get("recommended_feed_rate"), float) for r in rows):
        p = _figure(data, out_dir / LIVE_RUNS_FIGURE)
        images.append((p.name, "The demo's live runs: the twin's recommended feed after each run, M* per run"))
    section = (
        "<h2>The live twin (ur5e-twin demo)</h2>\n<p>What the twin node reported over DDS, run by run: the "
        "bundled drilling bags replayed by the sim node, then live holes drilled at the twin's recommended "
        f"feed (closed loop).</p>\n{table(headers, body)}\n{summary}"
    )
    return section, images
