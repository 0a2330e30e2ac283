"""The demo's live runs on the report page: written by the demo, read back, shown as a table and a chart."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any
from xml.etree import ElementTree

import pytest

from ur5e_impulse_twin.bag.analyze import analyze
from ur5e_impulse_twin.bag.live_runs import LIVE_RUNS_FIGURE, load_live_runs, save_live_runs
from ur5e_impulse_twin.bag.report import write_report
from ur5e_impulse_twin.bag.writer import write_run_bag
from ur5e_impulse_twin.core.synth import default_spec, synthesize_run


def _row(run: int, source: str, feed: float, mass: float, recommended: float) -> dict[str, Any]:
    return {
        "run": run,
        "source": source,
        "message": "estimated",
        "feed_rate": feed,
        "effective_mass": mass,
        "effective_inertia": 8.8e-6,
        "predicted_linear_impulse": 0.27,
        "measured_linear_impulse": 0.28,
        "recommended_feed_rate": recommended,
        "truth_effective_mass": 3.72,
    }


# What run_demo returns (ros/demo.py), with a run the twin could not estimate and a NaN it may carry.
DEMO_RESULT: dict[str, Any] = {
    "ok": True,
    "rows": [
        _row(1, "cal_drill_1200rpm_0p20mmps", 2e-4, 3.61, 5.1e-4),
        _row(2, "val_drill_1200rpm_0p70mmps", 7e-4, 3.72, 5.93e-4),
        {"run": 3, "source": "live hole 1 (recommendation)", "message": "too few chip windows"},
        {**_row(4, "live hole 2 (recommendation)", 5.93e-4, 3.70, 5.95e-4), "measured_linear_impulse": math.nan},
    ],
    "recommendations": [5.1e-4, 5.93e-4, 5.95e-4],
    "ground_truth_optimum": 6.01e-4,
    "final_recommendation": 5.95e-4,
    "converged_after_run": 3,  # the demo counts the runs that gave a recommendation: the third is run 4
    "report": "ignored",
}


def test_the_demos_file_round_trips_without_nan(tmp_path: Path) -> None:
    path = save_live_runs(tmp_path / "live_runs.json", DEMO_RESULT)
    data = load_live_runs(path)
    assert data is not None
    assert set(data) == {
        "rows",
        "recommendations",
        "ground_truth_optimum",
        "final_recommendation",
        "converged_after_run",
    }
    assert data["rows"][3]["measured_linear_impulse"] is None and data["rows"][1]["effective_mass"] == 3.72
    assert load_live_runs(tmp_path / "missing.json") is None
    (tmp_path / "other.json").write_text('{"runs": []}')
    assert load_live_runs(tmp_path / "other.json") is None


def test_the_report_shows_the_live_table_and_the_recommendation_over_runs(tmp_path: Path) -> None:
    run = synthesize_run(default_spec("drilling", feed_rate=7e-4, thickness=0.004, seed=1))
    analysis = analyze([write_run_bag(run, tmp_path / "bag")], jobs=1)
    data = load_live_runs(save_live_runs(tmp_path / "live_runs.json", DEMO_RESULT))
    page = write_report(analysis, tmp_path / "report", live_runs=data).read_text()
    assert "The live twin (ur5e-twin demo)" in page
    assert "<td>val_drill_1200rpm_0p70mmps</td>" in page and "too few chip windows" in page
    assert "<td>0.593</td>" in page  # the recommendation after run 2, in mm/s
    assert "converged to 0.595 mm/s (within 2 % from run 4 on)" in page and "(-1.0 %)" in page
    chart = ElementTree.parse(tmp_path / "report" / LIVE_RUNS_FIGURE).getroot()
    assert f'src="{LIVE_RUNS_FIGURE}"' in page
    texts = [t.text for t in chart.iter("{http://www.w3.org/2000/svg}text")]
    assert "ground-truth optimum" in texts and "within 2 % from run 4" in texts and "effective mass per run" in texts
    plain = write_report(analysis, tmp_path / "plain").read_text()
    assert "live twin" not in plain and not (tmp_path / "plain" / LIVE_RUNS_FIGURE).exists()


@pytest.mark.parametrize("rows", [[], [{"run": 1, "source": "x", "message": "no estimate"}]])
def test_no_figure_without_a_recommendation(tmp_path: Path, rows: list[dict[str, Any]]) -> None:
    from ur5e_impulse_twin.bag.live_runs import live_runs_section

    section, images = live_runs_section({"rows": rows}, tmp_path, lambda h, r: f"<table>{len(r)}</table>")
    assert images == [] and f"<table>{len(rows)}</table>" in section
