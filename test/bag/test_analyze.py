"""The bundled bag set and the bag -> analyze round trip (estimates, trends, optimum, validation, report)."""

from __future__ import annotations

import json
import os
from pathlib import Path
from xml.etree import ElementTree

import numpy as np
import pytest

from ur5e_impulse_twin.bag.analyze import Analysis, analyze
from ur5e_impulse_twin.bag.bundle import BUNDLE_SEED, bundle_plan
from ur5e_impulse_twin.bag.writer import write_run_bag
from ur5e_impulse_twin.cli import main
from ur5e_impulse_twin.core.synth import default_spec, synthesize_run

BAGS = Path(__file__).resolve().parents[2] / "bags"


@pytest.fixture(scope="module")
def bundled() -> Analysis:
    paths = sorted(p for p in BAGS.iterdir() if (p / "metadata.yaml").is_file())
    return analyze(paths)


def test_bundle_matches_its_plan_and_stays_small() -> None:
    plan = bundle_plan()
    names = sorted(p.name for p in BAGS.iterdir() if (p / "metadata.yaml").is_file())
    assert names == sorted(r.name for r in plan)
    size = sum(f.stat().st_size for f in BAGS.rglob("*") if f.is_file())
    assert size < 40e6  # the repository's budget for bags/ (the eq-23 set, the physics set, the UR-sensor runs)
    eq23 = sum(f.stat().st_size for r in plan for f in (BAGS / r.name).rglob("*") if f.is_file())
    assert eq23 < 22e6  # the eq-23 set's share
    kinds = {(r.task, r.overrides["rpm"], r.overrides["robot"]) for r in plan}
    assert kinds == {
        ("drilling", 1200.0, "rigid"),
        ("drilling", 370.0, "rigid"),
        ("milling", 1200.0, "rigid"),
        ("drilling", 1200.0, "free"),
        ("milling", 1200.0, "free"),
    }
    for task, rpm in (("drilling", 1200.0), ("drilling", 370.0), ("milling", 1200.0)):
        feeds = {
            r.overrides["feed_rate"]
            for r in plan
            if r.task == task and r.overrides["rpm"] == rpm and r.overrides["robot"] == "rigid"
        }
        assert len(feeds) >= 5
    validation = {(r.task, r.overrides["feed_rate"]) for r in plan if r.overrides["robot"] == "free"}
    assert validation == {("drilling", 4e-4), ("drilling", 7e-4), ("milling", 4e-4), ("milling", 1e-3)}


def test_every_bundled_run_within_5_percent_of_ground_truth(bundled: Analysis) -> None:
    assert len(bundled.runs) == 19
    for r in bundled.runs:
        assert r.error is None, r.name
        err = r.errors()
        assert err is not None
        assert abs(err["effective_mass"]) < 0.05, (r.name, err)
        assert abs(err["effective_inertia"]) < 0.05, (r.name, err)
        assert r.estimate is not None and r.estimate.chip_windows > 50


def test_every_bundled_run_full_phase_found_is_at_least_90_percent_of_the_true_one(bundled: Analysis) -> None:
    for r in bundled.runs:
        assert r.estimate is not None, r.name
        (a, b), (ta, tb) = r.estimate.phases["full"], r.facts["phases"]["full"]
        assert 0.90 <= (b - a) / (tb - ta) <= 1.02, (r.name, (a, b), (ta, tb))
        assert a >= ta - 1e-3 and b <= tb + 1e-3, r.name  # never reaching into a ramp


def test_recommended_drilling_feed_within_10_percent_of_ground_truth(bundled: Analysis) -> None:
    groups = {(g.key.task, g.key.rpm): g for g in bundled.groups}
    g = groups[("drilling", 1200.0)]
    assert g.recommended_feed is not None
    truth = g.truth_optimizations[1.0].optimal_feed
    assert g.recommended_feed == pytest.approx(truth, rel=0.10)
    # beta orders the optimum: more weight on M*, I* -> a lower feed.
    feeds = [g.optimizations[b].optimal_feed for b in sorted(g.optimizations)]
    assert feeds == sorted(feeds, reverse=True) and feeds[0] > feeds[-1]


def test_the_papers_method_gives_the_papers_optima_on_the_bundled_set(bundled: Analysis) -> None:
    """Figs 14-15 at beta = 1: 0.4 mm/s drilling at 1200 rpm, 1 mm/s milling (config/materials.yaml calibrated)."""
    groups = {(g["task"], g["rpm"]): g for g in bundled.to_dict()["groups"]}
    for key, paper in ((("drilling", 1200.0), 4e-4), (("milling", 1200.0), 1e-3)):
        g = groups[key]
        assert g["paper_optimum"]["feed"] == pytest.approx(paper, rel=1e-12), key  # a tested feed, exactly
        tested = g["optimizations"]["1.0"]["paper_optimum"]["tested_objective"]
        assert g["paper_optimum"]["objective"] == min(tested)
        # the continuous optimum of the same trends lands within 10 % of the paper's
        assert g["recommended_feed"] == pytest.approx(paper, rel=0.10), key


def test_trends_as_in_the_paper(bundled: Analysis) -> None:
    groups = {(g.key.task, g.key.rpm): g for g in bundled.groups}
    for key in (("drilling", 1200.0), ("drilling", 370.0), ("milling", 1200.0)):
        g = groups[key]
        assert g.mass_trend is not None and g.inertia_trend is not None
        assert g.mass_trend.slope > 0 and g.inertia_trend.slope > 0
        # linear in feed: the calibration points sit on the fitted line
        for r in g.calibration:
            assert r.estimate is not None
            assert r.estimate.effective_mass == pytest.approx(g.mass_trend(r.estimate.feed_rate), rel=0.02)
    hi, lo = groups[("drilling", 1200.0)], groups[("drilling", 370.0)]
    assert hi.mass_trend is not None and lo.mass_trend is not None
    for f in (2e-4, 5e-4, 8e-4):
        assert lo.mass_trend(f) > hi.mass_trend(f)


def test_validation_error_reported_in_newton_seconds(bundled: Analysis) -> None:
    d = bundled.to_dict()
    vals = {v["run"]: v for g in d["groups"] for v in g["validations"]}
    assert set(vals) == {
        "val_drill_1200rpm_0p40mmps",
        "val_drill_1200rpm_0p70mmps",
        "val_mill_1200rpm_0p40mmps",
        "val_mill_1200rpm_1p00mmps",
    }
    for name, v in vals.items():
        lin = v["linear"]
        assert v["windows"] > 100
        assert 0.0 < lin["mean_abs_error"] < 0.05, name  # the paper: 0.05 N s for drilling
        assert lin["mean_predicted"] == pytest.approx(lin["mean_measured"], rel=0.02)


@pytest.fixture(scope="module")
def fresh(tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    """Fresh synthetic bags, seeds unlike the bundle's."""
    out = tmp_path_factory.mktemp("fresh")
    paths = []
    for k, (task, robot, feed) in enumerate(
        [
            ("drilling", "rigid", 3e-4),
            ("drilling", "rigid", 8e-4),
            ("drilling", "free", 6e-4),
            ("milling", "free", 9e-4),
        ]
    ):
        extra = {"thickness": 0.004} if task == "drilling" else {"cut_length": 0.006}
        spec = default_spec(task, robot=robot, feed_rate=feed, seed=BUNDLE_SEED + 500 + k, **extra)
        paths.append(write_run_bag(synthesize_run(spec), out / f"{task}_{robot}_{k}"))
    return paths


def test_round_trip_through_the_command(fresh: list[Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    report = tmp_path / "report"
    rc = main(["analyze", *map(str, fresh), "--report", str(report), "--json"])
    out = capsys.readouterr().out
    assert rc == 0
    d = json.loads(out)
    assert len(d["runs"]) == 4
    for r in d["runs"]:
        for key in (
            "feed",
            "effective_mass",
            "effective_inertia",
            "effective_mass_std",
            "effective_inertia_std",
            "linear_impulse",
            "angular_impulse",
            "chip_windows",
        ):
            assert r[key] is not None and np.isfinite(r[key]), key
        assert abs(r["error_vs_truth"]["effective_mass"]) < 0.05
        assert abs(r["error_vs_truth"]["effective_inertia"]) < 0.05
    groups = {(g["task"], g["rpm"]): g for g in d["groups"]}
    drill = groups[("drilling", 1200.0)]
    assert drill["recommended_feed"] is not None and 3e-4 <= drill["recommended_feed"] <= 8e-4
    assert d["recommended_feed"]["drilling ABS 1200 rpm"] == drill["recommended_feed"]
    assert [v["run"] for v in drill["validations"]] == ["drilling_free_2"]
    page = (report / "index.html").read_text()
    figures = sorted(p.name for p in report.glob("*.svg"))
    assert {"trends_drilling.svg", "validation_drilling_free_2.svg", "runs.svg", "comparison.svg"} <= set(figures)
    assert any(n.startswith("objective_drilling_") for n in figures)
    for name in figures:
        assert f'<img src="{name}"' in page
        root = ElementTree.parse(report / name).getroot()  # well-formed XML, an SVG document
        assert root.tag == "{http://www.w3.org/2000/svg}svg"
    runs = ElementTree.parse(report / "runs.svg").getroot()
    titles = [t.text for t in runs.iter("{http://www.w3.org/2000/svg}text")]
    assert all(r["name"] in titles for r in d["runs"])  # one panel per run, titled with its name
    assert "drilling_free_2" in page and "recommended" in page


def test_analyze_text_output(fresh: list[Path], capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["analyze", str(fresh[0]), str(fresh[1]), "--jobs", "1"]) == 0
    out = capsys.readouterr().out
    assert "recommended feed (beta 1)" in out and "ground truth implies" in out


def test_bag_info_of_a_bundled_bag(capsys: pytest.CaptureFixture[str]) -> None:
    bag = BAGS / "val_drill_1200rpm_0p40mmps"
    assert main(["bag", "info", str(bag), "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    counts = {t["name"]: t["message_count"] for t in d["topics"]}
    assert counts["/joint_states"] == counts["/force_torque_sensor_broadcaster/wrench"] > 10000
    assert d["message_count"] == sum(counts.values()) == d["metadata_message_count"]
    assert d["duration"] == pytest.approx(31.47, abs=0.1)
    assert d["run"]["task"] == "drilling" and d["run"]["robot"] == "free"
    assert d["run"]["ground_truth"]["effective_mass"] > 0
    assert {t["type"] for t in d["topics"]} == {"sensor_msgs/msg/JointState", "geometry_msgs/msg/WrenchStamped"}


def test_bag_make_writes_what_it_says(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "made"
    argv = [
        "bag",
        "make",
        str(out),
        "--task",
        "milling",
        "--feed",
        "1.0",
        "--feed-unit",
        "mm/s",
        "--robot",
        "rigid",
        "--rate",
        "1000",
        "--cut-length",
        "0.006",
        "--seed",
        "3",
        "--json",
    ]
    assert main(argv) == 0
    made = json.loads(capsys.readouterr().out)
    assert made["run"]["sample_rate"] == 1000.0 and made["run"]["robot"] == "rigid"
    assert main(["bag", "info", str(out), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["message_count"] == made["messages"]
    wrench = next(t for t in info["topics"] if t["name"].endswith("wrench"))
    joints = next(t for t in info["topics"] if t["name"] == "/joint_states")
    assert wrench["message_count"] == pytest.approx(2 * joints["message_count"], rel=0.01)  # 1 kHz vs 500 Hz
    assert main(["bag", "make", str(out)]) == 2  # exists
    assert "exists" in capsys.readouterr().err
    assert os.path.isdir(out)


def test_thickness_is_the_plate_for_drilling_and_the_cut_for_milling(bundled: Analysis) -> None:
    """``analyze --thickness`` means what ``optimize --thickness`` does (core.calibration.task_length)."""
    from ur5e_impulse_twin.bag.analyze import build_group

    for g in bundled.groups:
        tip = float(g.calibration[0].facts.get("tip_length", 0.0) or 0.0)
        recorded = g.optimizations[1.0].time_model.length
        assert recorded == pytest.approx(float(g.calibration[0].facts["task_length"]))  # the bundle's job
        again = build_group(g.key, g.runs, (1.0,), thickness=0.004)
        expected = 0.004 + tip if g.key.task == "drilling" else 0.004
        assert again.optimizations[1.0].time_model.length == pytest.approx(expected, rel=1e-12)
        assert again.mass_trend == g.mass_trend and [r.name for r in again.calibration] == [
            r.name for r in g.calibration
        ]
