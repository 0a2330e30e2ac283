"""Benchmark: UR5eModel.state(q) next to Pinocchio's raw calls, and the Fig-9 workspace scan against its goal.

Per pose (issue 13): the ceiling is Pinocchio's raw ``crba`` + ``computeFrameJacobian`` (the two
calls no state can do without), measured interleaved with ``state(q)`` in this run; the goal is
state(q) with its mobility <= 3 x that. Also shown: the four Pinocchio calls state(q) makes (CRBA,
frame Jacobian, Cholesky, M^-1: the rest of state(q) is Python and numpy: two 6x6 products and the result),
state(q) plus the near-singular flag (what the online estimator and the workspace scan read; it adds
|det J|), and the straightforward state as it was (same Pinocchio quantities, numpy triu, solve, SVD, det).

Workspace (Figs 9-10, 4,480 points): ``scan_workspace`` against the 0.4 s goal, and the per-point
scan as it was (closed-form IK nearest the reference, straightforward state, per-point eq 23) in
this run, for the speed-up that does not depend on how busy the machine is. Not a test; never gates CI.
"""

from __future__ import annotations

import math
import sys
import time
import timeit
from collections.abc import Callable

import numpy as np
import pinocchio as pin

from ur5e_impulse_twin.core.errors import ModelError
from ur5e_impulse_twin.core.impulse import generalized_impulse, impulse_directions, robot_term
from ur5e_impulse_twin.core.process import Cutter, Process
from ur5e_impulse_twin.core.robot import UR5eModel, default_payload
from ur5e_impulse_twin.core.workspace import REFERENCE_Q, TOOL_DOWN, WorkspaceGrid, scan_workspace

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
STATE_GOAL = 3.0  # x the raw crba + frame Jacobian
SCAN_GOAL = 0.4  # s, the Fig-9 scan
ISSUE_OLD_SCAN = 1.95  # s, the per-point scan as the issue measured it


def best_of(fns: dict[str, Callable[[], object]], number: int, rounds: int) -> dict[str, float]:
    """Best time per call [s] of each function, the functions interleaved round by round."""
    best = dict.fromkeys(fns, math.inf)
    for _ in range(rounds):
        for name, fn in fns.items():
            best[name] = min(best[name], timeit.timeit(fn, number=number) / number)
    return best


def straightforward_state(model: UR5eModel, q: np.ndarray) -> tuple[np.ndarray, float, bool]:
    """state(q) as it was: joint Jacobians, all frames, CRBA mirrored by triu, solve, SVD, det."""
    mod, data = model.model, model.data
    pin.computeJointJacobians(mod, data, q)
    pin.updateFramePlacements(mod, data)
    jac = np.asarray(pin.getFrameJacobian(mod, data, model.tcp_frame, LWA)).copy()
    m = np.asarray(pin.crba(mod, data, q))
    m = np.triu(m) + np.triu(m, 1).T
    lam = jac @ np.linalg.solve(m, jac.T)
    lam = 0.5 * (lam + lam.T)
    np.linalg.svd(jac, compute_uv=False)
    w = float(abs(np.linalg.det(jac)))
    return lam, w, w < model.near_singular_manipulability


def per_point_scan(model: UR5eModel, process: Process, grid: WorkspaceGrid) -> int:
    """The Fig-9 scan point by point, as it was (branch nearest the reference at each point)."""
    kin = process.kinematics()
    xs, ys = grid.points_xy()
    done = 0
    for z in grid.levels():
        for x, y in zip(xs, ys, strict=True):
            try:
                sol = model.ik_nearest(TOOL_DOWN, (x, y, z), REFERENCE_Q)
            except ModelError:
                continue
            lam, _, near = straightforward_state(model, sol.q)
            if near:
                continue
            pin.framesForwardKinematics(model.model, model.data, sol.q)
            axis = np.asarray(model.data.oMf[model.tcp_frame].rotation)[:, 2]
            n_v, n_w = impulse_directions(process.task, axis)
            generalized_impulse(robot_term(lam, n_v, n_w), kin.chip_speed, kin.angular_speed, math.inf, math.inf)
            done += 1
    return done


def main() -> int:
    model = UR5eModel(default_payload())
    mod, data, tcp = model.model, model.data, model.tcp_frame
    q = REFERENCE_Q.copy()

    def ceiling() -> None:
        pin.crba(mod, data, q)
        pin.computeFrameJacobian(mod, data, q, tcp, LWA)

    def state_calls() -> None:
        pin.crba(mod, data, q)
        pin.computeFrameJacobian(mod, data, q, tcp, LWA)
        pin.cholesky.decompose(mod, data)
        pin.cholesky.computeMinv(mod, data)

    def old_calls() -> None:
        pin.computeJointJacobians(mod, data, q)
        pin.updateFramePlacements(mod, data)
        pin.getFrameJacobian(mod, data, tcp, LWA)
        pin.crba(mod, data, q)

    fns: dict[str, Callable[[], object]] = {
        "Pinocchio crba + computeFrameJacobian (ceiling)": ceiling,
        "Pinocchio calls of the old state(q)": old_calls,
        "Pinocchio calls of state(q)": state_calls,
        "state(q), with the mobility": lambda: model.state(q).mobility,
        "state(q) + near_singular (|det J|)": lambda: model.state(q).near_singular,
        "straightforward state(q), as it was": lambda: straightforward_state(model, q),
    }
    model.state(q)
    t = best_of(fns, number=5000, rounds=7)
    floor = t["Pinocchio crba + computeFrameJacobian (ceiling)"]
    print("Per pose (best of 7 interleaved rounds of 5000 calls)")
    print(f"{'':50s} {'us':>8s} {'x ceiling':>10s}")
    for name, sec in t.items():
        print(f"{name:50s} {sec * 1e6:8.2f} {sec / floor:10.2f}")
    ratio = t["state(q), with the mobility"] / floor
    verdict = "met" if ratio <= STATE_GOAL else "NOT met"
    print(f"goal: state(q) <= {STATE_GOAL:g} x ceiling -> {ratio:.2f} x, {verdict}")

    process = Process("drilling", 1200, 1e-3, Cutter(diameter=0.0055, teeth=2))
    grid = WorkspaceGrid()
    scan_workspace(model, process, grid=WorkspaceGrid(xy_step=0.3, z_step=0.3))  # warm up
    scans = []
    for _ in range(3):
        t0 = time.perf_counter()
        wm = scan_workspace(model, process, grid=grid)
        scans.append(time.perf_counter() - t0)
    t0 = time.perf_counter()
    per_point_scan(model, process, grid)
    old = time.perf_counter() - t0
    scan = min(scans)
    print(f"\nWorkspace scan, Fig 9 grid: {wm.x.size} points, {int(wm.reachable.sum())} reachable, branch {wm.branch}")
    print(f"  scan_workspace (best of 3)            {scan:7.3f} s  {scan / wm.x.size * 1e6:6.1f} us a point")
    print(f"  per-point scan as it was (this run)   {old:7.3f} s  {old / wm.x.size * 1e6:6.1f} us a point")
    asked = ISSUE_OLD_SCAN / SCAN_GOAL
    print(f"  speed-up {old / scan:.1f} x; the goal asks {asked:.1f} x ({ISSUE_OLD_SCAN} s -> {SCAN_GOAL} s)")
    scaled = scan * ISSUE_OLD_SCAN / old
    print(f"  scaled to the issue's machine (old scan {ISSUE_OLD_SCAN} s): {scaled:.3f} s")
    verdict = "met" if scan <= SCAN_GOAL else "NOT met on this (shared) machine"
    print(f"goal: scan <= {SCAN_GOAL} s -> {scan:.3f} s, {verdict}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
