"""``ur5e-twin bag make|info|bundle`` and ``analyze``: machining runs as rosbag2 bags.

bag make: synthesize one run (UR5e + FT sensor) into an MCAP bag; bag info: what a
bag holds (topics, counts actually readable, run facts); bag bundle: regenerate
the bundled set; analyze: M*, I*, trends, the optimal feed and validation from
bags, with run facts from flags or ``--facts`` for bags recorded without them.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from ..core.process import TASKS
from ..core.sensor import SENSOR_PROFILE_NAMES
from .args import (
    EXIT_USAGE,
    PROG,
    AddParser,
    Parser,
    UsageError,
    add_json,
    add_process,
    add_servo_bandwidth,
    add_tool,
    count_arg,
    feed_si,
    finite_arg,
    non_negative_arg,
    payload_from_args,
    positive_arg,
    process_from_args,
    seed_arg,
    setup_from_args,
)
from .output import emit, one_line, progress_named, warn

# ------------------------------------------------------------------ bag


def add_bag_parser(add_parser: AddParser) -> None:
    """The parser of ``bag`` and its commands (:data:`BAG_COMMANDS`: make, info, bundle)."""
    bag = add_parser("bag", help=f"machining runs as rosbag2 bags: {', '.join(BAG_COMMANDS)}")
    bag_sub = bag.add_subparsers(dest="bag_command", metavar="BAG_COMMAND", parser_class=Parser)
    for add_command_parser, _ in BAG_COMMANDS.values():
        add_command_parser(bag_sub.add_parser)


def cmd_bag(args: argparse.Namespace) -> int:
    if args.bag_command is None:
        raise UsageError(f"{PROG} bag: a command is required: {', '.join(BAG_COMMANDS)}")
    _, command = BAG_COMMANDS[args.bag_command]
    return command(args)


def add_bag_make_parser(add_parser: AddParser) -> None:
    """The parser of ``bag make``."""
    p = add_parser("make", help="synthesize one run (UR5e + FT sensor) into a rosbag2 MCAP bag")
    p.add_argument("out", metavar="BAG", help="the bag directory to write")
    add_process(p)
    p.add_argument("--material", default="ABS", help="workpiece material in config/materials.yaml (ABS)")
    p.add_argument("--thickness", type=positive_arg, metavar="M", help="plate thickness [m] (drilling depth)")
    p.add_argument("--cut-length", type=positive_arg, metavar="M", help="milling: length of the cut [m]")
    p.add_argument("--robot", default="free", help="free: the UR5e feeds (default) | rigid: a feed table does")
    p.add_argument(
        "--pose", nargs=3, type=finite_arg, metavar=("X", "Y", "Z"), help="where the tool meets the part [m], base_link"
    )
    p.add_argument("--rate", type=positive_arg, default=500.0, help="FT sample rate [Hz]: 500 (UR driver) or 1000")
    # issue 10: the run made by the forward-dynamics simulator (core/physics) instead of eq 23
    p.add_argument(
        "--model",
        choices=("impulse", "physics"),
        default="impulse",
        help="impulse: eq-23 synthesis (default) | physics: the servoed UR5e (or feed rig) integrated with aba",
    )
    p.add_argument(
        "--servo-bandwidth", type=positive_arg, default=10.0, metavar="HZ", help="--model physics: joint servo [Hz]"
    )
    p.add_argument(
        "--noise", type=non_negative_arg, default=1.0, help="sensor noise scale (0: ideal, 1: the profile's)"
    )
    p.add_argument(
        "--sensor",
        choices=SENSOR_PROFILE_NAMES,
        default="external",
        help="FT sensor profile: external (RFT76-class) or ur5e_builtin (the e-series wrist sensor, DESIGN §6)",
    )
    p.add_argument("--seed", type=seed_arg, default=0, help="random seed, a whole number >= 0 (default 0)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing bag")
    add_tool(p)
    add_json(p)


def _bag_make(args: argparse.Namespace) -> int:
    from ..bag.writer import write_run_bag
    from ..core.sensor import sensor_profile
    from ..core.synth import default_spec, synthesize_run

    args.command = "bag make"
    setup = setup_from_args(args)
    process = process_from_args(args, setup)
    if args.robot not in ("free", "rigid"):
        raise UsageError(f"{PROG} bag make: --robot must be free or rigid, got {args.robot!r}")
    overrides: dict[str, Any] = {
        "cutter": process.cutter,
        "rpm": process.rpm,
        "feed_rate": process.feed_rate,
        "payload": payload_from_args(args, setup),
        "material": args.material,
        "robot": args.robot,
        "seed": args.seed,
        "sensor": sensor_profile(args.sensor, rate=args.rate).scaled(args.noise),
    }
    if process.feed_rate <= 0.0:
        raise UsageError(f"{PROG} bag make: --feed must be > 0 for a machining run")
    for key, value in (("thickness", args.thickness), ("cut_length", args.cut_length)):
        if value is not None:
            overrides[key] = value
    if args.pose is not None:
        overrides["surface_point"] = tuple(args.pose)
    if args.feed_direction is not None:
        overrides["feed_direction"] = tuple(args.feed_direction)
    spec = default_spec(args.task, **overrides)
    if not args.overwrite and Path(args.out).exists() and (Path(args.out) / "metadata.yaml").is_file():
        raise UsageError(f"{PROG} bag make: {args.out}: already exists (--overwrite replaces it)")
    extra: dict[str, Any] = {}
    if args.model == "physics":
        from ..core.physics import physics_synth_run

        run, extra = physics_synth_run(spec, servo_bandwidth=args.servo_bandwidth)
    else:
        run = synthesize_run(spec)
    path = write_run_bag(run, args.out, overwrite=args.overwrite, extra_facts=extra or None)
    result = {
        "bag": str(path),
        "messages": int(run.joint_stamp.size + run.wrench_stamp.size),
        "run": {**run.facts(), **extra},
    }

    def render(r: dict[str, Any]) -> str:
        f = r["run"]
        gt = f["ground_truth"]
        return (
            f"wrote {r['bag']}: {r['messages']} messages, {f['task']} at {f['rpm']:g} rpm, "
            f"{f['feed_rate'] * 1000:g} mm/s, robot {f['robot']}, model {f.get('model', 'impulse')}\n"
            f"  ground truth M* = {gt['effective_mass']:.5g} kg, I* = {gt['effective_inertia']:.5g} kg m^2"
        )

    emit(result, args.json, render)
    return 0


def add_bag_info_parser(add_parser: AddParser) -> None:
    """The parser of ``bag info``."""
    p = add_parser("info", help="what a bag holds: topics, counts actually readable, run facts")
    p.add_argument("bag", metavar="BAG", help="a rosbag2 directory (or its metadata.yaml)")
    add_json(p)


def _bag_info(args: argparse.Namespace) -> int:
    from ..bag.load import run_facts
    from ..bag.reader import open_bag

    args.command = "bag info"
    info = open_bag(args.bag)
    d = info.to_dict()
    result = {
        "bag": str(info.path),
        "message_count": info.message_count,
        "metadata_message_count": info.metadata_message_count,
        "topics": [
            {
                "name": t.name,
                "type": t.msgtype,
                "message_count": t.read_count,
                "metadata_message_count": t.message_count,
            }
            for t in info.topics
        ],
        "duration": info.duration_s,
        "storage": info.storage,
        "version": info.version,
        "compression": d.get("chunk_compression") or info.compression_format or None,
        "run": run_facts(info) or None,
        "problems": list(info.problems),
        "notes": list(info.notes),
    }

    def render(r: dict[str, Any]) -> str:
        lines = [
            f"{r['bag']}: rosbag2 v{r['version']} ({r['storage']}), {r['message_count']} messages readable "
            f"of {r['metadata_message_count']} listed, {r['duration']:.3f} s",
        ]
        for t in r["topics"]:
            lines.append(f"  {t['name']:45s} {t['type']:35s} {t['message_count']:8d}")
        run = r["run"]
        if run:
            lines.append(
                f"  run: {run.get('task')} {run.get('material', '')} at {run.get('rpm')} rpm, "
                f"{(run.get('feed_rate') or 0) * 1000:g} mm/s, robot {run.get('robot')}"
            )
            gt = run.get("ground_truth")
            if gt:
                lines.append(
                    f"  ground truth M* = {gt['effective_mass']:.5g} kg, I* = {gt['effective_inertia']:.5g} kg m^2"
                )
        else:
            lines.append("  no run facts (give them to analyze with flags or --facts)")
        lines += [f"  problem: {p}" for p in r["problems"]]
        return "\n".join(lines)

    emit(result, args.json, render)
    return 0


def add_bag_bundle_parser(add_parser: AddParser) -> None:
    """The parser of ``bag bundle``."""
    p = add_parser("bundle", help="regenerate the bundled set (bags/): calibration + validation runs")
    p.add_argument("out", metavar="DIR", nargs="?", default="bags", help="folder (default bags)")
    add_json(p)


def _bag_bundle(args: argparse.Namespace) -> int:
    from ..bag.bundle import builtin_plan, bundle_plan, make_bundle

    args.command = "bag bundle"
    bar = progress_named("bundle")
    bar(0, len(bundle_plan()) + len(builtin_plan()), "")  # drawn at once on a terminal: each run takes about a second
    paths = make_bundle(args.out, progress=bar)
    result = {"bags": [str(p) for p in paths]}
    emit(result, args.json, lambda r: f"wrote {len(r['bags'])} bags into {args.out}")
    return 0


BAG_COMMANDS: dict[str, tuple[Callable[[AddParser], None], Callable[[argparse.Namespace], int]]] = {
    "make": (add_bag_make_parser, _bag_make),
    "info": (add_bag_info_parser, _bag_info),
    "bundle": (add_bag_bundle_parser, _bag_bundle),
}
"""The commands of ``bag``, in the order of its help: their parsers and what they run."""

# ------------------------------------------------------------------ analyze


def add_analyze_parser(add_parser: AddParser) -> None:
    """The parser of ``analyze``."""
    p = add_parser("analyze", help="M*, I*, trends, optimal feed and validation from machining bags")
    p.add_argument("bags", nargs="+", metavar="BAG", help="rosbag2 bags of machining runs")
    p.add_argument(
        "--report", metavar="DIR", help="write the report into DIR: index.html with the tables and its charts (SVG)"
    )
    p.add_argument(
        "--noise-sweep",
        metavar="FILE",
        help="with --report: show this sweep (noise_sweep.json of ur5e-twin noise-sweep) in its Sensor noise section",
    )
    p.add_argument("--beta", nargs="+", type=non_negative_arg, default=[0.5, 1.0, 2.0], help="betas of eq 24")
    p.add_argument("--jobs", type=int, help="parallel processes (default: the number of cores)")
    g = p.add_argument_group("run facts for bags recorded without them (ros2 bag record of a real cell)")
    g.add_argument("--facts", metavar="YAML", help="facts file: task, rpm, teeth, diameter, robot, feed_rate, ...")
    g.add_argument("--task", help="drilling | milling")
    g.add_argument("--rpm", type=positive_arg, help="spindle speed [rpm]")
    g.add_argument("--teeth", type=count_arg, help="teeth of the tool")
    g.add_argument("--diameter", type=positive_arg, metavar="M", help="tool diameter [m]")
    g.add_argument("--chip-radius", type=positive_arg, metavar="M", help="chip radius [m]")
    g.add_argument(
        "--robot",
        help="free (the UR5e fed) | rigid (a feed mechanism did; give --feed) | servo (the UR5e fed under its joint "
        "servo: robot term over the chip window, give --servo-bandwidth; rigid-robot runs stay rigid)",
    )
    add_servo_bandwidth(g)
    g.add_argument("--feed", type=positive_arg, help="feed of a rigid-robot run [m/s or --feed-unit]")
    g.add_argument("--feed-unit", choices=("m/s", "mm/s"), default="m/s", help="unit of --feed")
    g.add_argument("--thickness", type=positive_arg, metavar="M", help="plate thickness / cut length of the job [m]")
    g.add_argument("--material", help="workpiece material (grouping label)")
    g.add_argument("--tool-mass", type=non_negative_arg, metavar="KG", help="payload mass [kg]")
    g.add_argument("--tool-com", nargs=3, type=finite_arg, metavar=("X", "Y", "Z"), help="payload CoM in tool0 [m]")
    g.add_argument("--tool-inertia", nargs=3, type=non_negative_arg, metavar=("IXX", "IYY", "IZZ"), help="[kg m^2]")
    g.add_argument("--tcp", nargs=3, type=finite_arg, metavar=("X", "Y", "Z"), help="TCP offset from tool0 [m]")
    add_json(p)


def _analyze_overrides(args: argparse.Namespace) -> dict[str, Any]:
    from ..core.config import load_yaml

    facts: dict[str, Any] = {}
    if args.facts:
        facts.update(load_yaml(args.facts))
    flags = {
        "task": args.task,
        "rpm": args.rpm,
        "teeth": args.teeth,
        "diameter": args.diameter,
        "chip_radius": args.chip_radius,
        "robot": args.robot,
        "servo_bandwidth": args.servo_bandwidth,
        "feed_rate": feed_si(args.feed, args.feed_unit),
        "thickness": args.thickness,
        "material": args.material,
        "tool_mass": args.tool_mass,
        "tool_com": args.tool_com,
        "tool_inertia": args.tool_inertia,
        "tcp": args.tcp,
    }
    if args.task is not None and args.task not in TASKS:
        raise UsageError(f"{PROG} analyze: unknown task {args.task!r} (choose {' or '.join(TASKS)})")
    if args.robot is not None and args.robot not in ("free", "rigid", "servo"):
        raise UsageError(f"{PROG} analyze: --robot must be free, rigid or servo, got {args.robot!r}")
    if args.robot == "servo" and args.servo_bandwidth is None:
        raise UsageError(f"{PROG} analyze: --robot servo needs --servo-bandwidth HZ")
    facts.update({k: v for k, v in flags.items() if v is not None})
    return facts


STORAGE_SUFFIXES = (".mcap", ".db3", ".zstd")


def bag_arguments(paths: list[str]) -> tuple[list[str], list[str]]:
    """The bags among ``paths`` (as ``analyze bags/*`` gives them) and notes on what was left out.

    A folder that is no bag but holds bags stands for those bags; a file that is neither
    a metadata.yaml nor a storage file (``bags/README.md``) is skipped with a note when
    other arguments remain. Anything else is passed on, so a single wrong path is the
    reader's one error line.
    """
    bags: list[str] = []
    notes: list[str] = []
    for text in paths:
        path = Path(text)
        if path.is_dir() and not (path / "metadata.yaml").is_file():
            inside = sorted(str(d) for d in path.iterdir() if (d / "metadata.yaml").is_file())
            if inside:
                notes.append(f"{text}: a folder of {len(inside)} bags; analysing them")
                bags += inside
                continue
        if path.is_file() and path.name != "metadata.yaml" and path.suffix not in STORAGE_SUFFIXES and len(paths) > 1:
            notes.append(f"{text}: skipped (a file, not a rosbag2 bag directory)")
            continue
        bags.append(text)
    return (bags, notes) if bags else (list(paths), [])


def cmd_analyze(args: argparse.Namespace) -> int:
    from ..bag.analyze import analyze

    if args.jobs is not None and args.jobs < 1:
        raise UsageError(f"{PROG} analyze: --jobs must be >= 1, got {args.jobs}")
    overrides = _analyze_overrides(args)
    sweep = None
    if args.noise_sweep is not None:
        if not args.report:
            raise UsageError(f"{PROG} analyze: --noise-sweep needs --report DIR (the sweep is shown in the report)")
        from ..core.noise_sweep import load_sweep

        sweep = load_sweep(args.noise_sweep)  # read and checked before the analysis: a bad file fails at once
    paths, notes = bag_arguments(list(args.bags))
    for note in notes:
        print(one_line(f"{PROG} analyze: note: {note}"), file=sys.stderr)
    bar = progress_named("analyze")
    bar(0, len(paths), "")  # drawn at once on a terminal: the first bag takes seconds
    analysis = analyze(
        paths,
        overrides=overrides,
        betas=args.beta,
        thickness=args.thickness,
        jobs=args.jobs,
        progress=bar,
    )
    result = analysis.to_dict()
    for r in analysis.runs:
        if r.error:
            print(one_line(f"{PROG} analyze: {r.error}"), file=sys.stderr)
        for problem in r.problems:
            warn("analyze", f"{r.name}: {problem}")
    estimated = any(r.estimate is not None for r in analysis.runs)
    if args.report and estimated:
        from ..bag.report import write_report

        result["report"] = str(
            write_report(analysis, args.report, noise_sweep=sweep, noise_sweep_source=args.noise_sweep or "")
        )

    def render(r: dict[str, Any]) -> str:
        lines = [
            f"{len(r['runs'])} runs, {r['messages']} messages, {r['duration']:.1f} s of data in {r['wall_time']:.2f} s "
            f"({r['real_time_factor']:.0f}x real time)",
            f"  {'run':32s} {'feed':>8s} {'windows':>7s} {'F_hat N s':>10s} {'M* kg':>18s} {'I* kg m^2':>20s}"
            f" {'err M*':>7s} {'err I*':>7s}",
        ]
        for run in r["runs"]:
            if run["error"]:
                lines.append(f"  {run['name']:32s} not estimated: {run['error']}")
                continue
            e = run.get("error_vs_truth") or {}
            em = f"{100 * e['effective_mass']:+.2f}%" if e else ""
            ei = f"{100 * e['effective_inertia']:+.2f}%" if e else ""
            lines.append(
                f"  {run['name']:32s} {run['feed'] * 1000:6.3f}mm/s {run['chip_windows']:7d} "
                f"{run['linear_impulse']:10.4g} {run['effective_mass']:9.4g}±{run['effective_mass_std']:<8.2g}"
                f" {run['effective_inertia']:10.4g}±{run['effective_inertia_std']:<9.2g} {em:>7s} {ei:>7s}"
            )
        for g in r["groups"]:
            rec = g["recommended_feed"]
            truth = g["recommended_feed_truth"]
            line = f"  {g['task']} {g['material']} {g['rpm']:g} rpm: recommended feed (beta 1) "
            line += "n/a" if rec is None else f"{rec * 1000:.4g} mm/s"
            if truth is not None and rec is not None:
                line += f" (ground truth implies {truth * 1000:.4g} mm/s, {100 * (rec / truth - 1):+.2f} %)"
            if g.get("paper_optimum"):
                paper = g["paper_optimum"]["feed"]
                line += f"; the paper's method (lowest O of the tested feeds) {paper * 1000:.4g} mm/s"
            lines.append(line)
            for v in g["validations"]:
                lines.append(
                    f"    validation {v['run']}: linear impulse mean |error| {v['linear']['mean_abs_error']:.3g} N s,"
                    f" angular {v['angular']['mean_abs_error']:.3g} N m s over {v['windows']} chip windows"
                )
            for note in g["notes"]:
                lines.append(f"    note: {note}")
        if "report" in r:
            lines.append(f"  report: {r['report']}")
        return "\n".join(lines)

    if not estimated:
        return EXIT_USAGE  # the errors are on stderr; no summary of nothing
    emit(result, args.json, render)
    return 0


COMMANDS: dict[str, Callable[[argparse.Namespace], int]] = {"bag": cmd_bag, "analyze": cmd_analyze}


def add_parsers(add_parser: AddParser) -> None:
    """The parsers of bag and analyze, in this order."""
    add_bag_parser(add_parser)
    add_analyze_parser(add_parser)
