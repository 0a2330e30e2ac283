"""The bundled bag set (``bags/``): the paper's protocol (sections V-VI) as synthetic runs.

Calibration runs with a rigid feed mechanism (the arm locked, the part fed) at five
feeds each for drilling at 1200 and 370 rpm and milling at 1200 rpm, on calibration
coupons (6 mm plates, 8 mm cuts: the same chips as the 10 mm job in less bag);
validation runs with the UR5e feeding (free robot): drilling the 10 mm ABS plate at
0.4 and 0.7 mm/s, milling a 10 mm cut at 0.4 and 1.0 mm/s. Every run's facts say
the job (10 mm plate / cut) as ``task_length`` so the optimum is for the job.

Regenerate with ``ur5e-twin bag bundle bags`` (``make bags``); the seeds are fixed.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..core.robot import UR5eModel
from ..core.synth import default_spec, synthesize_run
from .writer import write_run_bag

BUNDLE_SEED = 1000
JOB_THICKNESS = 0.010  # m: the paper's 10 mm ABS plate
JOB_CUT = 0.010  # m: the paper's 10 mm wide plate


@dataclass(frozen=True)
class BundledRun:
    """One run of the bundle: its bag name and the RunSpec overrides."""

    name: str
    task: str
    overrides: dict[str, Any]


def _mmps(f: float) -> str:
    return f"{f * 1000:.2f}".replace(".", "p") + "mmps"


def bundle_plan() -> list[BundledRun]:
    """The runs of ``bags/`` in order."""
    plan: list[BundledRun] = []
    i = 0
    for task, rpm, feeds, extra in (
        ("drilling", 1200.0, (2e-4, 3.5e-4, 5e-4, 6.5e-4, 8e-4), {"thickness": 0.006}),
        ("drilling", 370.0, (2e-4, 3.5e-4, 5e-4, 6.5e-4, 8e-4), {"thickness": 0.006}),
        ("milling", 1200.0, (4e-4, 6e-4, 8e-4, 1.0e-3, 1.2e-3), {"cut_length": 0.008}),
    ):
        for f in feeds:
            kind = "drill" if task == "drilling" else "mill"
            plan.append(
                BundledRun(
                    f"cal_{kind}_{rpm:.0f}rpm_{_mmps(f)}",
                    task,
                    {
                        "rpm": rpm,
                        "feed_rate": f,
                        "robot": "rigid",
                        "seed": BUNDLE_SEED + i,
                        "surface_point": (0.42 + 0.012 * (i % 5), 0.05 + 0.03 * (i // 5), 0.15),
                        **extra,
                    },
                )
            )
            i += 1
    validation: tuple[tuple[str, tuple[float, ...]], ...] = (("drilling", (4e-4, 7e-4)), ("milling", (4e-4, 1.0e-3)))
    for task, val_feeds in validation:
        for f in val_feeds:
            kind = "drill" if task == "drilling" else "mill"
            plan.append(
                BundledRun(
                    f"val_{kind}_1200rpm_{_mmps(f)}",
                    task,
                    {
                        "rpm": 1200.0,
                        "feed_rate": f,
                        "robot": "free",
                        "seed": BUNDLE_SEED + i,
                        "surface_point": (0.50, -0.10 + 0.05 * (i % 4), 0.15),
                        "thickness": JOB_THICKNESS,
                        "cut_length": JOB_CUT,
                    },
                )
            )
            i += 1
    return plan


def make_bundle(
    out_dir: str | os.PathLike[str],
    *,
    overwrite: bool = True,
    progress: Callable[[int, int, str], None] | None = None,
) -> list[Path]:
    """Synthesize and write every bundled run into ``out_dir``; return the bag paths."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    plan = bundle_plan()
    models: dict[str, UR5eModel] = {}
    paths: list[Path] = []
    for k, run in enumerate(plan):
        spec = default_spec(run.task, **run.overrides)
        model = models.setdefault(run.task, UR5eModel(spec.payload))
        synth = synthesize_run(spec, model)
        tip = spec.cutter.tip_length if spec.task == "drilling" else 0.0
        job = JOB_THICKNESS + tip if spec.task == "drilling" else JOB_CUT
        paths.append(
            write_run_bag(synth, out / run.name, overwrite=overwrite, extra_facts={"task_length": job, "bundle": True})
        )
        if progress:
            progress(k + 1, len(plan), run.name)
    return paths
