"""The ``ur5e-twin`` command: the impulse model offline.

Subcommands: impulse, ellipsoid, workspace, optimize, demo. Every subcommand
takes ``--json`` (one JSON object on stdout, SI units) and prints a readable
summary otherwise. Bad input: one line on stderr, exit code 2.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import re
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, NoReturn

import numpy as np

from .core.environment import cutting_force, cutting_torque
from .core.errors import TwinError
from .core.impulse import BeltedEllipsoid, belted_ellipsoid, impulse_directions
from .core.optimize import FeedTrial, JointTorqueLimit, TimeModel, fit_time_model, optimize_feed
from .core.predict import ImpulsePrediction, predict_impulse
from .core.process import TASKS, Cutter, Process, chip_kinematics
from .core.robot import JOINT_NAMES, Payload, RobotState, UR5eModel
from .core.tool import ToolSetup, load_tool_setup
from .core.workspace import WorkspaceGrid, scan_workspace

PROG = "ur5e-twin"
EXIT_USAGE = 2


class UsageError(Exception):
    """Bad command-line input; becomes one line on stderr and exit code 2."""


class _Parser(argparse.ArgumentParser):
    """argparse with errors as one line (no usage dump) and exit code 2.

    Negative numbers in any float notation (``-1e-5``, ``-.5``) are values, not options.
    """

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = re.compile(r"^-(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?$|^-inf$")

    def error(self, message: str) -> NoReturn:
        raise UsageError(f"{self.prog}: {message}")


# ------------------------------------------------------------------ arg types


def _finite(text: str) -> float:
    try:
        x = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(x):
        raise argparse.ArgumentTypeError(f"must be finite, got {text!r}")
    return x


def _positive(text: str) -> float:
    x = _finite(text)
    if x <= 0.0:
        raise argparse.ArgumentTypeError(f"must be > 0, got {text!r}")
    return x


def _non_negative(text: str) -> float:
    x = _finite(text)
    if x < 0.0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {text!r}")
    return x


def _positive_or_inf(text: str) -> float:
    try:
        x = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if math.isnan(x) or x <= 0.0:
        raise argparse.ArgumentTypeError(f"must be > 0 or inf, got {text!r}")
    return x


def _seed(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a whole number >= 0, got {text!r}") from None
    if n < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {text!r}")
    return n


def _teeth(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a whole number >= 1, got {text!r}") from None
    if n < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {text!r}")
    return n


# ------------------------------------------------------------------ parser


def _add_json(p: argparse.ArgumentParser) -> None:
    p.add_argument("--json", action="store_true", help="print one JSON object (SI units) instead of text")


def _add_q(p: argparse.ArgumentParser, required: bool = True) -> None:
    p.add_argument(
        "--q",
        nargs="+",
        type=_finite,
        metavar="Q",
        required=required,
        help="six joint positions [rad], chain order shoulder_pan ... wrist_3",
    )


def _add_tool(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("tool payload (defaults: config/tool_drill.yaml or tool_mill.yaml)")
    g.add_argument("--tool-config", metavar="YAML", help="tool set-up file (see config/tool_drill.yaml)")
    g.add_argument("--tool-mass", type=_non_negative, metavar="KG", help="payload mass [kg] (0: bare arm)")
    g.add_argument("--tool-com", nargs=3, type=_finite, metavar=("X", "Y", "Z"), help="payload CoM in tool0 [m]")
    g.add_argument(
        "--tool-inertia", nargs=3, type=_non_negative, metavar=("IXX", "IYY", "IZZ"), help="about the CoM [kg m^2]"
    )
    g.add_argument("--tcp", nargs=3, type=_finite, metavar=("X", "Y", "Z"), help="TCP offset from tool0 [m]")


def _add_process(p: argparse.ArgumentParser, feed_default_help: str = "from the tool config") -> None:
    g = p.add_argument_group("process")
    g.add_argument("--task", default="drilling", help=f"{' | '.join(TASKS)} (default drilling)")
    g.add_argument("--rpm", type=_positive, help="spindle speed [rpm] (default 1200)")
    g.add_argument("--feed", type=_non_negative, help=f"feed rate [m/s, or --feed-unit] ({feed_default_help})")
    g.add_argument("--feed-unit", choices=("m/s", "mm/s"), default="m/s", help="unit of --feed (default m/s)")
    g.add_argument("--teeth", type=_teeth, help="number of teeth / flutes (drill 2, cutter 100)")
    g.add_argument("--diameter", type=_positive, metavar="M", help="tool diameter [m] (drill 0.0055)")
    g.add_argument("--chip-radius", type=_positive, metavar="M", help="chip radius [m] (default D/4 drill, D/2 mill)")
    g.add_argument(
        "--feed-direction", nargs=3, type=_finite, metavar=("X", "Y", "Z"), help="world feed direction (milling: -y)"
    )


def _add_environment(p: argparse.ArgumentParser, default: str) -> None:
    g = p.add_argument_group("environment")
    g.add_argument(
        "--effective-mass", type=_positive_or_inf, metavar="KG", help=f"M* [kg], inf = fixed environment ({default})"
    )
    g.add_argument(
        "--effective-inertia", type=_positive_or_inf, metavar="KGM2", help=f"I* [kg m^2], inf = fixed ({default})"
    )
    g.add_argument("--robot", default="free", help="free (paper's model, default) | rigid (locked robot)")


def build_parser() -> argparse.ArgumentParser:
    """The ``ur5e-twin`` argument parser."""
    parser = _Parser(
        prog=PROG,
        description=(
            "Digital twin of a UR5e doing light machining: the generalized impulse model "
            "(Imran et al., IEEE Access 2022) offline. SI units throughout (feeds in m/s)."
        ),
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)

    p = sub.add_parser("impulse", help="predicted linear/angular impulse at a pose (eq 23)")
    _add_q(p)
    _add_process(p)
    _add_environment(p, "default from the tool config")
    _add_tool(p)
    _add_json(p)

    p = sub.add_parser("ellipsoid", help="belted ellipsoids of linear and angular impulse (Fig. 8)")
    _add_q(p)
    p.add_argument("--linear-speed", type=_positive, default=0.05, help="contact speed [m/s] (default 0.05)")
    p.add_argument("--angular-speed", type=_positive, default=20.0, help="angular speed [rad/s] (default 20)")
    p.add_argument("--png", metavar="FILE", help="write the belted ellipsoids as a PNG")
    p.add_argument("--task", default="drilling", help="selects the default tool payload (drilling | milling)")
    _add_tool(p)
    _add_json(p)

    p = sub.add_parser("workspace", help="impulse and manipulability maps over the workspace (Figs. 9-10)")
    _add_process(p, "default 1 mm/s")
    p.add_argument("--step", type=_positive, default=0.05, metavar="M", help="xy grid step [m] (default 0.05)")
    p.add_argument("--z-step", type=_positive, default=0.05, metavar="M", help="height step [m] (default 0.05)")
    p.add_argument(
        "--tolerance", type=_positive, default=0.10, help="recommended: within this fraction of the max (0.10)"
    )
    _add_environment(p, "default inf: fixed environment, as the paper")
    _add_tool(p)
    p.add_argument("--png", metavar="FILE", help="write the maps as a PNG")
    p.add_argument("--points", action="store_true", help="with --json: include every grid point")
    _add_json(p)

    p = sub.add_parser("optimize", help="optimal feed rate from calibration runs (eqs 24-25)")
    p.add_argument("--feeds", nargs="+", type=_positive, metavar="F", help="tested feed rates [m/s or --feed-unit]")
    p.add_argument("--feed-unit", choices=("m/s", "mm/s"), default="m/s", help="unit of feeds and --f-min/--f-max")
    p.add_argument("--effective-mass", nargs="+", type=_positive, metavar="M", help="M* per feed [kg]")
    p.add_argument("--effective-inertia", nargs="+", type=_positive, metavar="I", help="I* per feed [kg m^2]")
    p.add_argument("--times", nargs="+", type=_positive, metavar="T", help="task time per feed [s]")
    p.add_argument("--thickness", type=_positive, metavar="L", help="plate thickness / cut length [m]: t = L/f")
    p.add_argument("--forces", nargs="+", type=_non_negative, metavar="F", help="measured cutting force per feed [N]")
    p.add_argument("--torques", nargs="+", type=_non_negative, metavar="T", help="measured torque per feed [N m]")
    p.add_argument(
        "--table", metavar="CSV", help="CSV with columns feed, effective_mass, effective_inertia[, time, force, torque]"
    )
    p.add_argument("--beta", type=_non_negative, default=1.0, help="priority of M*, I* over task time (default 1)")
    p.add_argument("--f-min", type=_positive, help="lowest candidate feed (default: lowest tested)")
    p.add_argument("--f-max", type=_positive, help="highest candidate feed (default: highest tested)")
    p.add_argument("--force-max", type=_positive, help="force limit [N] (default: the sensor range)")
    p.add_argument("--torque-max", type=_positive, help="torque limit [N m] (default: the sensor range)")
    p.add_argument("--task", default="drilling", help="drilling | milling (tool defaults, forces from M*, I*)")
    p.add_argument("--rpm", type=_positive, help="spindle speed [rpm] of the runs (default 1200)")
    p.add_argument("--teeth", type=_teeth, help="teeth of the tool")
    p.add_argument("--diameter", type=_positive, help="tool diameter [m]")
    p.add_argument("--chip-radius", type=_positive, help="chip radius [m]")
    _add_q(p, required=False)
    p.add_argument("--png", metavar="FILE", help="write O(f) for beta 0.5, 1, 2 and the chosen beta as a PNG")
    p.add_argument("--tool-config", metavar="YAML", help="tool set-up file")
    _add_json(p)

    bag = sub.add_parser("bag", help="machining runs as rosbag2 bags: make, info, bundle")
    bag_sub = bag.add_subparsers(dest="bag_command", metavar="BAG_COMMAND", parser_class=_Parser)
    p = bag_sub.add_parser("make", help="synthesize one run (UR5e + FT sensor) into a rosbag2 MCAP bag")
    p.add_argument("out", metavar="BAG", help="the bag directory to write")
    _add_process(p)
    p.add_argument("--material", default="ABS", help="workpiece material in config/materials.yaml (ABS)")
    p.add_argument("--thickness", type=_positive, metavar="M", help="plate thickness [m] (drilling depth)")
    p.add_argument("--cut-length", type=_positive, metavar="M", help="milling: length of the cut [m]")
    p.add_argument("--robot", default="free", help="free: the UR5e feeds (default) | rigid: a feed table does")
    p.add_argument(
        "--pose", nargs=3, type=_finite, metavar=("X", "Y", "Z"), help="where the tool meets the part [m], base_link"
    )
    p.add_argument("--rate", type=_positive, default=500.0, help="FT sample rate [Hz]: 500 (UR driver) or 1000")
    p.add_argument("--noise", type=_non_negative, default=1.0, help="sensor noise scale (0: ideal, 1: RFT76)")
    p.add_argument("--seed", type=_seed, default=0, help="random seed, a whole number >= 0 (default 0)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing bag")
    _add_tool(p)
    _add_json(p)
    p = bag_sub.add_parser("info", help="what a bag holds: topics, counts actually readable, run facts")
    p.add_argument("bag", metavar="BAG", help="a rosbag2 directory (or its metadata.yaml)")
    _add_json(p)
    p = bag_sub.add_parser("bundle", help="regenerate the bundled set (bags/): calibration + validation runs")
    p.add_argument("out", metavar="DIR", nargs="?", default="bags", help="folder (default bags)")
    _add_json(p)

    p = sub.add_parser("analyze", help="M*, I*, trends, optimal feed and validation from machining bags")
    p.add_argument("bags", nargs="+", metavar="BAG", help="rosbag2 bags of machining runs")
    p.add_argument("--report", metavar="DIR", help="write PNGs and index.html into DIR")
    p.add_argument("--beta", nargs="+", type=_non_negative, default=[0.5, 1.0, 2.0], help="betas of eq 24")
    p.add_argument("--jobs", type=int, help="parallel processes (default: the number of cores)")
    g = p.add_argument_group("run facts for bags recorded without them (ros2 bag record of a real cell)")
    g.add_argument("--facts", metavar="YAML", help="facts file: task, rpm, teeth, diameter, robot, feed_rate, ...")
    g.add_argument("--task", help="drilling | milling")
    g.add_argument("--rpm", type=_positive, help="spindle speed [rpm]")
    g.add_argument("--teeth", type=_teeth, help="teeth of the tool")
    g.add_argument("--diameter", type=_positive, metavar="M", help="tool diameter [m]")
    g.add_argument("--chip-radius", type=_positive, metavar="M", help="chip radius [m]")
    g.add_argument("--robot", help="free (the UR5e fed) | rigid (a feed mechanism did; give --feed)")
    g.add_argument("--feed", type=_positive, help="feed of a rigid-robot run [m/s or --feed-unit]")
    g.add_argument("--feed-unit", choices=("m/s", "mm/s"), default="m/s", help="unit of --feed")
    g.add_argument("--thickness", type=_positive, metavar="M", help="plate thickness / cut length of the job [m]")
    g.add_argument("--material", help="workpiece material (grouping label)")
    g.add_argument("--tool-mass", type=_non_negative, metavar="KG", help="payload mass [kg]")
    g.add_argument("--tool-com", nargs=3, type=_finite, metavar=("X", "Y", "Z"), help="payload CoM in tool0 [m]")
    g.add_argument("--tool-inertia", nargs=3, type=_non_negative, metavar=("IXX", "IYY", "IZZ"), help="[kg m^2]")
    g.add_argument("--tcp", nargs=3, type=_finite, metavar=("X", "Y", "Z"), help="TCP offset from tool0 [m]")
    _add_json(p)

    p = sub.add_parser("demo", help="sim node + twin node over DDS: bundled runs, a live closed loop, the report")
    p.add_argument("--out", default="out/demo", metavar="DIR", help="logs, store and report (default out/demo)")
    p.add_argument("--bags", metavar="DIR", help="the bundled bags (default: the package's bags/)")
    p.add_argument("--rate", type=_positive, default=3.0, help="replay speed (default 3)")
    p.add_argument("--holes", type=_teeth, default=4, help="live closed-loop holes (default 4)")
    _add_json(p)

    p = sub.add_parser("tour", help="a short tour of the model on the default UR5e + drill (no ROS)")
    p.add_argument("--out", default="out/tour", metavar="DIR", help="where to write the PNGs (default out/tour)")
    _add_json(p)
    return parser


# ------------------------------------------------------------------ helpers


def _jsonable(obj: Any) -> Any:
    """Plain JSON values: numpy -> Python, non-finite floats -> None."""
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist())
    if isinstance(obj, (np.floating, float)):
        x = float(obj)
        return x if math.isfinite(x) else None
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, np.bool_):
        return bool(obj)
    return obj


def _line(text: str) -> str:
    """``text`` as one line: line breaks and other control characters escaped as in Python.

    Messages name paths and topics from the input, and a file name may hold a
    newline; an error stays one line on stderr.
    """
    return "".join(ch if ch.isprintable() else repr(ch)[1:-1] for ch in text)


def _emit(result: dict[str, Any], as_json: bool, render: Callable[[dict[str, Any]], str]) -> None:
    if as_json:
        sys.stdout.write(json.dumps(_jsonable(result), allow_nan=False) + "\n")
    else:
        sys.stdout.write(render(result) + "\n")


def _q(args: argparse.Namespace) -> np.ndarray:
    values = args.q
    if values is None or len(values) != 6:
        got = 0 if values is None else len(values)
        raise UsageError(f"{PROG} {args.command}: --q needs six joint values (UR5e), got {got}")
    return np.asarray(values, dtype=float)


def _setup(args: argparse.Namespace) -> ToolSetup:
    task = getattr(args, "task", "drilling")
    if task not in TASKS:
        raise UsageError(f"{PROG} {args.command}: unknown task {task!r} (choose {' or '.join(TASKS)})")
    return load_tool_setup(args.tool_config if getattr(args, "tool_config", None) else task)


def _payload(args: argparse.Namespace, setup: ToolSetup) -> Payload:
    base = setup.payload
    return Payload(
        mass=base.mass if args.tool_mass is None else args.tool_mass,
        com=base.com if args.tool_com is None else tuple(args.tool_com),
        inertia=(0.0, 0.0, 0.0)
        if args.tool_mass == 0 and args.tool_inertia is None
        else base.inertia
        if args.tool_inertia is None
        else tuple(args.tool_inertia),
        tcp=base.tcp if args.tcp is None else tuple(args.tcp),
    )


def _feed(value: float | None, unit: str) -> float | None:
    if value is None:
        return None
    return value / 1000.0 if unit == "mm/s" else value


def _process(args: argparse.Namespace, setup: ToolSetup, feed_default: float | None = None) -> Process:
    cutter = Cutter(
        diameter=setup.cutter.diameter if args.diameter is None else args.diameter,
        teeth=setup.cutter.teeth if args.teeth is None else args.teeth,
        chip_radius=setup.cutter.chip_radius if args.chip_radius is None else args.chip_radius,
        tip_length=setup.cutter.tip_length,
    )
    feed = _feed(getattr(args, "feed", None), getattr(args, "feed_unit", "m/s"))
    if feed is None:
        feed = setup.feed_rate if feed_default is None else feed_default
    return Process(task=args.task, rpm=setup.rpm if args.rpm is None else args.rpm, feed_rate=feed, cutter=cutter)


def _robot_mode(args: argparse.Namespace) -> str:
    if args.robot not in ("free", "rigid"):
        raise UsageError(f"{PROG} {args.command}: --robot must be free or rigid, got {args.robot!r}")
    return str(args.robot)


def _feed_direction(args: argparse.Namespace, setup: ToolSetup) -> Any:
    if args.feed_direction is not None:
        return args.feed_direction
    return setup.feed_direction if args.task == "milling" else None


def _vec(v: Sequence[float] | None, fmt: str = "{:+.4f}") -> str:
    return "n/a" if v is None else "[" + ", ".join(fmt.format(x) for x in v) + "]"


# ------------------------------------------------------------------ commands


def _impulse_prediction(args: argparse.Namespace) -> ImpulsePrediction:
    q = _q(args)
    setup = _setup(args)
    model = UR5eModel(_payload(args, setup))
    process = _process(args, setup)
    m_star = setup.effective_mass if args.effective_mass is None else args.effective_mass
    i_star = setup.effective_inertia if args.effective_inertia is None else args.effective_inertia
    pred = predict_impulse(
        model, q, process, m_star, i_star, robot_mode=_robot_mode(args), feed_direction=_feed_direction(args, setup)
    )
    return pred


def cmd_impulse(args: argparse.Namespace) -> int:
    result = _impulse_prediction(args).to_dict()
    if result["near_singular"]:
        w = result["manipulability"]
        print(f"{PROG} impulse: warning: near-singular configuration (manipulability {w:.3g})", file=sys.stderr)
    if result["singular"]:
        print(
            f"{PROG} impulse: warning: the impulse system is singular (the robot cannot yield to a fixed "
            "environment along n_v / about n_omega): no impulse",
            file=sys.stderr,
        )

    def render(r: dict[str, Any]) -> str:
        lines = [
            f"UR5e {r['task']} at q = {_vec(r['q'], '{:.3f}')} rad, robot {r['robot']}",
            f"  TCP position          {_vec(r['tcp_position'])} m   manipulability {r['manipulability']:.4g}",
            f"  spindle               {r['rpm']:g} rpm -> |omega| = {r['angular_speed']:.2f} rad/s, "
            f"{r['teeth']} teeth, D = {r['diameter'] * 1000:g} mm, r_c = {r['chip_radius'] * 1000:.3g} mm",
            f"  feed                  {r['feed_rate'] * 1000:g} mm/s along n_v = {_vec(r['n_v'])}",
            f"  chip contact time     {r['contact_time'] * 1000:.3f} ms (eq 15)",
            f"  chip speed |v_c|      {r['chip_speed']:.4f} m/s (eq 10), lead {r['lead'] * 1e6:.3f} um/rad, "
            f"chip width {r['chip_width'] * 1000:.3f} mm",
            f"  environment           M* = {r['effective_mass']:.4g} kg, I* = {r['effective_inertia']:.4g} kg m^2",
        ]
        if r["singular"]:
            lines.append("  impulse               none: the system is singular here (fixed environment)")
        else:
            lines += [
                f"  linear impulse        {r['linear_impulse']:.5g} N s along n_v",
                f"  angular impulse       {r['angular_impulse']:.5g} N m s about n_omega = {_vec(r['n_omega'])}",
            ]
        return "\n".join(lines)

    _emit(result, args.json, render)
    return 0


def _ellipsoid_result(
    model: UR5eModel, q: np.ndarray, lin_speed: float, ang_speed: float
) -> tuple[dict[str, Any], BeltedEllipsoid, BeltedEllipsoid, RobotState]:
    st = model.state(q)
    lin = belted_ellipsoid(st.mobility[:3, :3], lin_speed)
    ang = belted_ellipsoid(st.mobility[3:, 3:], ang_speed)
    axes = {}
    for name, u in (("x", (1.0, 0.0, 0.0)), ("y", (0.0, 1.0, 0.0)), ("z", (0.0, 0.0, 1.0))):
        axes[name] = {"linear": lin.along(u), "angular": ang.along(u)}
    best_feed_axis = max(axes, key=lambda a: axes[a]["linear"])
    best_spindle_axis = min(axes, key=lambda a: axes[a]["angular"])
    result = {
        "q": q.tolist(),
        "tcp_position": st.tcp_position.tolist(),
        "manipulability": st.manipulability,
        "near_singular": bool(st.near_singular or lin.singular or ang.singular),
        "linear": {
            "speed": lin_speed,
            "directions": lin.directions.tolist(),
            "radii": lin.radii.tolist(),
            "singular": lin.singular,
        },
        "angular": {
            "speed": ang_speed,
            "directions": ang.directions.tolist(),
            "radii": ang.radii.tolist(),
            "singular": ang.singular,
        },
        "recommended_feed_direction": lin.directions[:, 0].tolist(),
        "recommended_spindle_direction": ang.directions[:, 2].tolist(),
        "world_axes": axes,
        "recommended_feed_axis": best_feed_axis,
        "recommended_spindle_axis": best_spindle_axis,
    }
    return result, lin, ang, st


def cmd_ellipsoid(args: argparse.Namespace) -> int:
    q = _q(args)
    setup = _setup(args)
    model = UR5eModel(_payload(args, setup))
    result, lin, ang, st = _ellipsoid_result(model, q, args.linear_speed, args.angular_speed)
    if args.png:
        from .plots import plot_belted_ellipsoids

        result["png"] = str(
            plot_belted_ellipsoids(lin, ang, args.png, q=q.tolist(), tcp_position=st.tcp_position.tolist())
        )
    if result["near_singular"]:
        print(
            f"{PROG} ellipsoid: warning: near-singular configuration (manipulability {result['manipulability']:.3g}); "
            "impulse unbounded along the lost direction",
            file=sys.stderr,
        )

    def render(r: dict[str, Any]) -> str:
        lines = [f"Belted ellipsoids at TCP {_vec(r['tcp_position'])} m (environment fixed)"]
        for key, unit, speed in (("linear", "N s", "m/s"), ("angular", "N m s", "rad/s")):
            e = r[key]
            lines.append(f"  {key} impulse at {e['speed']:g} {speed}:")
            for k in range(3):
                d = [row[k] for row in e["directions"]]
                rad = e["radii"][k]
                lines.append(
                    f"    axis {_vec(d)}  {rad:.4g} {unit}" if math.isfinite(rad) else f"    axis {_vec(d)}  unbounded"
                )
        lines.append(
            f"  recommended feed direction     {_vec(r['recommended_feed_direction'])} (largest linear impulse)"
        )
        lines.append(
            f"  recommended spindle direction  {_vec(r['recommended_spindle_direction'])} (smallest angular impulse)"
        )
        feed_axis, spindle_axis = r["recommended_feed_axis"], r["recommended_spindle_axis"]
        lines.append(f"  among world axes: feed along {feed_axis}, spindle about {spindle_axis}")
        if "png" in r:
            lines.append(f"  wrote {r['png']}")
        return "\n".join(lines)

    _emit(result, args.json, render)
    return 0


def _progress(label: str) -> Callable[[int, int], None]:
    def report(done: int, total: int) -> None:
        if sys.stderr.isatty():
            width = 30
            filled = int(width * done / max(total, 1))
            sys.stderr.write(f"\r{label} [{'#' * filled}{'.' * (width - filled)}] {done}/{total}")
            if done >= total:
                sys.stderr.write("\n")
            sys.stderr.flush()

    return report


def cmd_workspace(args: argparse.Namespace) -> int:
    setup = _setup(args)
    model = UR5eModel(_payload(args, setup))
    process = _process(args, setup, feed_default=1e-3)
    mode = _robot_mode(args)
    if mode == "rigid":
        raise UsageError(f"{PROG} workspace: --robot rigid makes the map independent of the pose; use free")
    grid = WorkspaceGrid(xy_step=args.step, z_step=args.z_step)
    if not 0.0 < args.tolerance < 1.0:
        raise UsageError(f"{PROG} workspace: --tolerance must lie in (0, 1), got {args.tolerance:g}")
    wm = scan_workspace(
        model,
        process,
        grid=grid,
        effective_mass=math.inf if args.effective_mass is None else args.effective_mass,
        effective_inertia=math.inf if args.effective_inertia is None else args.effective_inertia,
        feed_direction=_feed_direction(args, setup),
        tolerance=args.tolerance,
        progress=_progress("workspace"),
    )
    result: dict[str, Any] = {
        "task": wm.task,
        "rpm": wm.rpm,
        "feed_rate": wm.feed_rate,
        "effective_mass": wm.effective_mass,
        "effective_inertia": wm.effective_inertia,
        "grid": {
            "radius": [grid.radius_min, grid.radius_max],
            "z": [grid.z_min, grid.z_max],
            "xy_step": grid.xy_step,
            "z_step": grid.z_step,
            "tool_orientation": "TCP z along -world z (pointing down), TCP x along world x",
            "ik_branch": "closed-form branch nearest q_ref = [0, -1.7, 1.9, -1.77, -pi/2, 0] (elbow up, wrist down)",
        },
        **wm.summary(),
    }
    if args.points:
        keep = wm.reachable
        result["grid_points"] = [
            {
                "x": float(wm.x[i]),
                "y": float(wm.y[i]),
                "z": float(wm.z[i]),
                "manipulability": float(wm.manipulability[i]),
                "linear_impulse": float(wm.linear_impulse[i]),
                "angular_impulse": float(wm.angular_impulse[i]),
                "singular": bool(wm.singular[i]),
                "recommended": bool(wm.recommended[i]),
            }
            for i in np.flatnonzero(keep)
        ]
    if args.png:
        from .plots import plot_workspace

        result["png"] = str(plot_workspace(wm, args.png))

    def render(r: dict[str, Any]) -> str:
        rr = r["recommended_region"]
        lines = [
            f"Workspace scan, {r['task']} at {r['rpm']:g} rpm, {r['feed_rate'] * 1000:g} mm/s, tool pointing down",
            f"  points {r['points']}, reachable {r['reachable']}, near-singular {r['singular']}",
            f"  linear impulse   {r['linear_impulse_range'][0]:.4g} .. {r['linear_impulse_range'][1]:.4g} N s",
            f"  angular impulse  {r['angular_impulse_range'][0]:.4g} .. {r['angular_impulse_range'][1]:.4g} N m s",
            f"  manipulability   {r['manipulability_range'][0]:.4g} .. {r['manipulability_range'][1]:.4g}",
            f"  recommended region ({rr['rule']}): {rr['points']} points ({rr['fraction'] * 100:.1f} %)",
        ]
        if rr["points"]:
            lines.append(
                f"    z {rr['z_range'][0] * 1000:.0f} .. {rr['z_range'][1] * 1000:.0f} mm, "
                f"radius {rr['radius_range'][0] * 1000:.0f} .. {rr['radius_range'][1] * 1000:.0f} mm"
            )
        lines.append("  per height:  z [mm]  linear impulse min..max [N s]  recommended")
        for lv in r["levels"]:
            if lv["valid"]:
                lines.append(
                    f"    {lv['z'] * 1000:6.0f}   {lv['linear_impulse_min']:.4g} .. {lv['linear_impulse_max']:.4g}"
                    f"   {lv['recommended_fraction'] * 100:5.1f} %"
                )
        if "png" in r:
            lines.append(f"  wrote {r['png']}")
        return "\n".join(lines)

    _emit(result, args.json, render)
    return 0


def _read_table(path: str) -> dict[str, list[float]]:
    try:
        with open(path, newline="", encoding="utf-8") as fh:
            rows = list(csv.DictReader(fh))
    except OSError as exc:
        raise UsageError(f"{PROG} optimize: cannot read --table {path}: {exc.strerror or exc}") from None
    except (csv.Error, UnicodeDecodeError) as exc:
        raise UsageError(f"{PROG} optimize: --table {path} is not a UTF-8 CSV file: {exc}") from None
    if not rows:
        raise UsageError(f"{PROG} optimize: --table {path} has no rows")
    cols: dict[str, list[float]] = {}
    for name in ("feed", "effective_mass", "effective_inertia", "time", "force", "torque"):
        if name in rows[0]:
            try:
                values = [float(r[name]) for r in rows]
            except (TypeError, ValueError):
                raise UsageError(f"{PROG} optimize: --table {path}: column {name!r} has a non-number") from None
            if not all(math.isfinite(v) for v in values):
                raise UsageError(f"{PROG} optimize: --table {path}: column {name!r} must be finite")
            cols[name] = values
    for name in ("feed", "effective_mass", "effective_inertia"):
        if name not in cols:
            raise UsageError(f"{PROG} optimize: --table {path} needs a column {name!r}")
    return cols


def cmd_optimize(args: argparse.Namespace) -> int:
    if args.task not in TASKS:
        raise UsageError(f"{PROG} optimize: unknown task {args.task!r} (choose {' or '.join(TASKS)})")
    setup = load_tool_setup(args.tool_config if args.tool_config else args.task)
    scale = 1e-3 if args.feed_unit == "mm/s" else 1.0
    if args.table:
        cols = _read_table(args.table)
        feeds = [f * scale for f in cols["feed"]]
        masses, inertias = cols["effective_mass"], cols["effective_inertia"]
        given = {"time": args.times, "force": args.forces, "torque": args.torques}
        for name, flag in (("time", "--times"), ("force", "--forces"), ("torque", "--torques")):
            if name in cols and given[name] is not None:
                raise UsageError(f"{PROG} optimize: {flag} and the --table column {name!r} both give {name}s")
        times = cols.get("time", args.times)
        forces = cols.get("force", args.forces)
        torques = cols.get("torque", args.torques)
    else:
        if args.feeds is None or args.effective_mass is None or args.effective_inertia is None:
            raise UsageError(f"{PROG} optimize: give --feeds, --effective-mass and --effective-inertia, or --table")
        feeds = [f * scale for f in args.feeds]
        masses, inertias = args.effective_mass, args.effective_inertia
        times, forces, torques = args.times, args.forces, args.torques
    n = len(feeds)
    for name, values in (
        ("--effective-mass", masses),
        ("--effective-inertia", inertias),
        ("--times", times),
        ("--forces", forces),
        ("--torques", torques),
    ):
        if values is not None and len(values) != n:
            raise UsageError(f"{PROG} optimize: {name} has {len(values)} values for {n} feeds")
    if times is None and args.thickness is None:
        raise UsageError(f"{PROG} optimize: give --times (one per feed) or --thickness")
    if times is not None:
        time_model = fit_time_model(feeds, times)
    else:
        tip = setup.cutter.tip_length if args.task == "drilling" else 0.0
        time_model = TimeModel.from_length(args.thickness + tip)
    cutter = Cutter(
        diameter=setup.cutter.diameter if args.diameter is None else args.diameter,
        teeth=setup.cutter.teeth if args.teeth is None else args.teeth,
        chip_radius=setup.cutter.chip_radius if args.chip_radius is None else args.chip_radius,
    )
    rpm = setup.rpm if args.rpm is None else args.rpm
    r_c = cutter.chip_radius_for(args.task)
    kins = [chip_kinematics(rpm, f, cutter.teeth, r_c) for f in feeds]
    # Without measured forces, each run's cutting force and torque follow from its
    # M*, I* through eqs 9 and 14 (F_c = M* |v_c| / dt_c, T_c = I* |omega| / dt_c).
    if forces is None:
        forces = [cutting_force(m, k.contact_time, k.chip_speed) for m, k in zip(masses, kins, strict=False)]
    if torques is None:
        torques = [cutting_torque(i, k.contact_time, k.angular_speed) for i, k in zip(inertias, kins, strict=False)]
    trials = [
        FeedTrial(
            feed_rate=feeds[i],
            effective_mass=masses[i],
            effective_inertia=inertias[i],
            task_time=None if times is None else times[i],
            force=forces[i],
            torque=torques[i],
        )
        for i in range(n)
    ]
    joint_limit = None
    if args.q is not None:
        q = _q(args)
        model = UR5eModel(setup.payload)
        st = model.state(q)
        n_v, n_w = impulse_directions(args.task, st.tool_axis, setup.feed_direction if args.task == "milling" else None)
        joint_limit = JointTorqueLimit.from_jacobian(
            st.jacobian, n_v, n_w, model.gravity_torque(q), model.effort_limit, JOINT_NAMES
        )
    force_max = setup.force_range if args.force_max is None else args.force_max
    torque_max = setup.torque_range if args.torque_max is None else args.torque_max
    common: dict[str, Any] = dict(
        f_min=None if args.f_min is None else args.f_min * scale,
        f_max=None if args.f_max is None else args.f_max * scale,
        time_model=time_model,
        force_max=force_max,
        torque_max=torque_max,
        joint_limit=joint_limit,
    )
    opt = optimize_feed(trials, beta=args.beta, **common)
    result = opt.to_dict()
    result["force_max"] = force_max
    result["torque_max"] = torque_max
    if args.png:
        from .plots import plot_objective

        curves = {}
        for beta in sorted({0.5, 1.0, 2.0, float(args.beta)}):
            curves[beta] = optimize_feed(trials, beta=beta, **common).to_dict()
        result["png"] = str(
            plot_objective(curves, args.png, title=f"{args.task} at {rpm:g} rpm: O(f), eq 24", tested=feeds)
        )

    def render(r: dict[str, Any]) -> str:
        lines = [
            f"Feed optimisation (eq 24, beta = {r['beta']:g}) over {len(feeds)} tested feeds",
            f"  optimal feed       {r['optimal_feed'] * 1000:.4g} mm/s  (O = {r['optimal_objective']:.4f})",
            f"  best tested feed   {r['best_tested_feed'] * 1000:.4g} mm/s",
            f"  active constraint  {r['active_constraint'] or 'none'}"
            + (f" (at {r['at_bound']})" if r.get("at_bound") else ""),
            f"  limits             force {force_max:g} N, torque {torque_max:g} N m"
            + (", joint torques at --q" if joint_limit is not None else ""),
        ]
        if "png" in r:
            lines.append(f"  wrote {r['png']}")
        return "\n".join(lines)

    _emit(result, args.json, render)
    return 0


def cmd_bag(args: argparse.Namespace) -> int:
    if args.bag_command is None:
        raise UsageError(f"{PROG} bag: a command is required: make, info, bundle")
    return {"make": _bag_make, "info": _bag_info, "bundle": _bag_bundle}[args.bag_command](args)


def _bag_make(args: argparse.Namespace) -> int:
    from .bag.writer import write_run_bag
    from .core.synth import SensorModel, default_spec, synthesize_run

    args.command = "bag make"
    setup = _setup(args)
    process = _process(args, setup)
    if args.robot not in ("free", "rigid"):
        raise UsageError(f"{PROG} bag make: --robot must be free or rigid, got {args.robot!r}")
    overrides: dict[str, Any] = {
        "cutter": process.cutter,
        "rpm": process.rpm,
        "feed_rate": process.feed_rate,
        "payload": _payload(args, setup),
        "material": args.material,
        "robot": args.robot,
        "seed": args.seed,
        "sensor": SensorModel(rate=args.rate).scaled(args.noise),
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
    run = synthesize_run(spec)
    path = write_run_bag(run, args.out, overwrite=args.overwrite)
    result = {"bag": str(path), "messages": int(run.joint_stamp.size + run.wrench_stamp.size), "run": run.facts()}

    def render(r: dict[str, Any]) -> str:
        f = r["run"]
        gt = f["ground_truth"]
        return (
            f"wrote {r['bag']}: {r['messages']} messages, {f['task']} at {f['rpm']:g} rpm, "
            f"{f['feed_rate'] * 1000:g} mm/s, robot {f['robot']}\n"
            f"  ground truth M* = {gt['effective_mass']:.5g} kg, I* = {gt['effective_inertia']:.5g} kg m^2"
        )

    _emit(result, args.json, render)
    return 0


def _bag_info(args: argparse.Namespace) -> int:
    from .bag.load import run_facts
    from .bag.reader import open_bag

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
                lines.append(f"  ground truth M* = {gt['effective_mass']:.5g} kg, I* = {gt['effective_inertia']:.5g}")
        else:
            lines.append("  no run facts (give them to analyze with flags or --facts)")
        lines += [f"  problem: {p}" for p in r["problems"]]
        return "\n".join(lines)

    _emit(result, args.json, render)
    return 0


def _bag_bundle(args: argparse.Namespace) -> int:
    from .bag.bundle import make_bundle

    args.command = "bag bundle"
    paths = make_bundle(args.out, progress=_progress_named("bundle"))
    result = {"bags": [str(p) for p in paths]}
    _emit(result, args.json, lambda r: f"wrote {len(r['bags'])} bags into {args.out}")
    return 0


def _progress_named(label: str) -> Callable[[int, int, str], None]:
    bar = _progress(label)

    def report(done: int, total: int, name: str) -> None:
        bar(done, total)

    return report


def _analyze_overrides(args: argparse.Namespace) -> dict[str, Any]:
    from .core.config import load_yaml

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
        "feed_rate": _feed(args.feed, args.feed_unit),
        "thickness": args.thickness,
        "material": args.material,
        "tool_mass": args.tool_mass,
        "tool_com": args.tool_com,
        "tool_inertia": args.tool_inertia,
        "tcp": args.tcp,
    }
    if args.task is not None and args.task not in TASKS:
        raise UsageError(f"{PROG} analyze: unknown task {args.task!r} (choose {' or '.join(TASKS)})")
    if args.robot is not None and args.robot not in ("free", "rigid"):
        raise UsageError(f"{PROG} analyze: --robot must be free or rigid, got {args.robot!r}")
    facts.update({k: v for k, v in flags.items() if v is not None})
    return facts


def cmd_analyze(args: argparse.Namespace) -> int:
    from .bag.analyze import analyze

    if args.jobs is not None and args.jobs < 1:
        raise UsageError(f"{PROG} analyze: --jobs must be >= 1, got {args.jobs}")
    overrides = _analyze_overrides(args)
    task_length = None
    if args.thickness is not None:
        task_length = args.thickness
    analysis = analyze(
        args.bags,
        overrides=overrides,
        betas=args.beta,
        task_length=task_length,
        jobs=args.jobs,
        progress=_progress_named("analyze"),
    )
    result = analysis.to_dict()
    for r in analysis.runs:
        if r.error:
            print(_line(f"{PROG} analyze: {r.error}"), file=sys.stderr)
        for problem in r.problems:
            print(_line(f"{PROG} analyze: warning: {r.name}: {problem}"), file=sys.stderr)
    estimated = any(r.estimate is not None for r in analysis.runs)
    if args.report and estimated:
        from .bag.report import write_report

        result["report"] = str(write_report(analysis, args.report))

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
    _emit(result, args.json, render)
    return 0


def cmd_tour(args: argparse.Namespace) -> int:
    from .demo import run_tour

    result = run_tour(Path(args.out), verbose=not args.json)
    if args.json:
        _emit(result, True, lambda r: "")
    return 0


def cmd_demo(args: argparse.Namespace) -> int:
    from .core.config import bags_dir
    from .ros.demo import run_demo

    bags = Path(args.bags) if args.bags else bags_dir()
    try:
        result = run_demo(Path(args.out), bags, rate=args.rate, holes=args.holes, verbose=not args.json)
    except (RuntimeError, FileNotFoundError) as exc:
        print(f"{PROG} demo: error: {exc}", file=sys.stderr)
        return 1
    if args.json:
        _emit(result, True, lambda r: "")
    if not result.get("ok"):
        print(f"{PROG} demo: the twin produced no estimate", file=sys.stderr)
        return 1
    return 0


COMMANDS: dict[str, Callable[[argparse.Namespace], int]] = {
    "impulse": cmd_impulse,
    "ellipsoid": cmd_ellipsoid,
    "workspace": cmd_workspace,
    "optimize": cmd_optimize,
    "bag": cmd_bag,
    "analyze": cmd_analyze,
    "demo": cmd_demo,
    "tour": cmd_tour,
}


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``ur5e-twin``; returns the exit code."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except UsageError as exc:
        print(_line(str(exc)), file=sys.stderr)
        return EXIT_USAGE
    if args.command is None:
        print(f"{PROG}: a command is required: {', '.join(COMMANDS)} (see {PROG} --help)", file=sys.stderr)
        return EXIT_USAGE
    try:
        return COMMANDS[args.command](args)
    except UsageError as exc:
        print(_line(str(exc)), file=sys.stderr)
    except TwinError as exc:
        print(_line(f"{PROG} {args.command}: error: {exc}"), file=sys.stderr)
    except BrokenPipeError:
        return 0
    except KeyboardInterrupt:
        print(f"{PROG} {args.command}: interrupted", file=sys.stderr)
        return 130
    return EXIT_USAGE


if __name__ == "__main__":
    sys.exit(main())
