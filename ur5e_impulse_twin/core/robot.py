"""The UR5e as a Pinocchio model: kinematics, joint-space inertia, mobility at the TCP, IK.

The model is built in code from UR's published parameters (``config/ur5e.yaml``)
in the form of the official ROS 2 description: world frame ``base_link``, six
revolute joints about their local z axes, ``tool0`` on ``wrist_3_link``. A tool
payload (FT sensor + spindle: mass, centre of mass, inertia) is rigidly attached
at ``tool0`` and the TCP (drill tip / cutter centre) is ``tool0`` translated by
the TCP offset, with tool0's axes (as the UR controller's ``tool0_controller``).

Robot term of the impulse model (paper eqs 5-8)::

    Lambda_r^-1(q) = J M^-1 J^T = [[U, V], [V^T, W]]

with J the 6x6 TCP Jacobian (linear rows first, LOCAL_WORLD_ALIGNED: world
axes at the TCP) and M(q) the joint-space inertia (CRBA, with payload).

One :class:`UR5eModel` owns one ``pinocchio.Data``: never share an instance
between threads or between the twin and a simulator; make one each.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from .config import load_config
from .errors import ModelError
from .validate import non_negative, vector

JOINT_NAMES: tuple[str, ...] = (
    "shoulder_pan_joint",
    "shoulder_lift_joint",
    "elbow_joint",
    "wrist_1_joint",
    "wrist_2_joint",
    "wrist_3_joint",
)

Array = NDArray[np.float64]

# Manipulability |det J| below which a configuration counts as near-singular. The
# UR5e reaches ~0.06 in its well-conditioned drilling poses; 1e-3 is about 2 % of that,
# where the smallest singular value of J has typically dropped below ~0.02.
NEAR_SINGULAR_MANIPULABILITY = 1e-3


@dataclass(frozen=True)
class Payload:
    """Tool payload rigidly attached at ``tool0`` and the TCP offset.

    mass [kg] (0: bare arm), com [m] in tool0, inertia [kg m^2]: principal moments
    (ixx, iyy, izz) about the CoM along tool0's axes, tcp [m]: tool0 -> TCP.
    """

    mass: float = 0.0
    com: tuple[float, float, float] = (0.0, 0.0, 0.0)
    inertia: tuple[float, float, float] = (0.0, 0.0, 0.0)
    tcp: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        non_negative("tool mass", self.mass)
        vector("tool CoM", self.com)
        vector("TCP offset", self.tcp)
        inertia = vector("tool inertia", self.inertia)
        if np.any(inertia < 0.0):
            raise ModelError(f"tool inertia must be >= 0 (got {inertia.tolist()})")
        ixx, iyy, izz = inertia
        tol = 1e-12 + 1e-9 * float(inertia.sum())
        if ixx + iyy < izz - tol or iyy + izz < ixx - tol or izz + ixx < iyy - tol:
            raise ModelError(
                f"tool inertia {inertia.tolist()} violates the triangle inequality (ixx + iyy >= izz, ...): "
                "no rigid body has these principal moments"
            )
        if self.mass == 0.0 and np.any(inertia > 0.0):
            raise ModelError("tool inertia must be 0 when the tool mass is 0")

    @classmethod
    def from_config(cls, data: dict[str, Any]) -> Payload:
        """Build from a tool config mapping (``payload: {mass, com, inertia}``, ``tcp``)."""
        try:
            p = data.get("payload", {})
            return cls(
                mass=float(p.get("mass", 0.0)),
                com=tuple(float(x) for x in p.get("com", (0.0, 0.0, 0.0))),  # type: ignore[arg-type]
                inertia=tuple(float(x) for x in p.get("inertia", (0.0, 0.0, 0.0))),  # type: ignore[arg-type]
                tcp=tuple(float(x) for x in data.get("tcp", (0.0, 0.0, 0.0))),  # type: ignore[arg-type]
            )
        except (TypeError, ValueError, AttributeError) as exc:
            raise ModelError(f"tool config is malformed: {exc}") from None


def default_payload() -> Payload:
    """The package default: drill spindle on an RFT76 sensor (``config/tool_drill.yaml``)."""
    return Payload.from_config(load_config("tool_drill"))


def _se3(xyz: Sequence[float], rpy: Sequence[float]) -> pin.SE3:
    """URDF origin: translation xyz, rotation Rz(yaw) Ry(pitch) Rx(roll)."""
    return pin.SE3(pin.rpy.rpyToMatrix(*[float(a) for a in rpy]), np.asarray(xyz, dtype=float))


@dataclass(frozen=True)
class RobotState:
    """Kinematic and dynamic quantities at one configuration (SI, world axes at the TCP)."""

    q: Array
    tcp_rotation: Array  # 3x3, TCP axes in base_link
    tcp_position: Array  # m, in base_link
    jacobian: Array  # 6x6, [v; omega] of the TCP, LOCAL_WORLD_ALIGNED
    mass_matrix: Array  # 6x6 [kg m^2], symmetric
    mobility: Array  # Lambda_r^-1 = J M^-1 J^T, 6x6
    manipulability: float  # |det J|
    singular_values: Array  # of J, descending
    near_singular: bool = field(default=False)

    @property
    def tool_axis(self) -> Array:
        """Unit spindle axis = TCP z axis in base_link."""
        return self.tcp_rotation[:, 2].copy()


class UR5eModel:
    """UR5e + tool payload as a Pinocchio model (one ``Data`` per instance)."""

    def __init__(
        self,
        payload: Payload | None = None,
        description: dict[str, Any] | None = None,
        near_singular_manipulability: float = NEAR_SINGULAR_MANIPULABILITY,
    ) -> None:
        self.payload = payload if payload is not None else Payload()
        self.description = description if description is not None else load_config("ur5e")
        self.near_singular_manipulability = float(near_singular_manipulability)
        self.model = self._build(self.description, self.payload)
        self.data = self.model.createData()
        self.tcp_frame = self.model.getFrameId("tcp")
        self.tool0_frame = self.model.getFrameId("tool0")
        lim = self.description["limits"]
        self.effort_limit: Array = np.asarray(lim["effort"], dtype=float)
        self.velocity_limit: Array = np.asarray(lim["velocity"], dtype=float)
        self.position_min: Array = np.asarray(lim["position_min"], dtype=float)
        self.position_max: Array = np.asarray(lim["position_max"], dtype=float)
        base = _se3((0.0, 0.0, 0.0), self.description["base_rpy"])
        self._base_in_world = base  # DH base frame `base` in base_link
        self._tcp_offset = pin.SE3(np.eye(3), np.asarray(self.payload.tcp, dtype=float))

    @staticmethod
    def _build(desc: dict[str, Any], payload: Payload) -> pin.Model:
        try:
            model = pin.Model()
            model.name = str(desc.get("name", "ur5e"))
            parent = 0
            prev_frame = 0
            lim = desc["limits"]
            placement = _se3((0.0, 0.0, 0.0), desc["base_link_inertia_rpy"])
            for i, joint in enumerate(desc["joints"]):
                placement = placement * _se3(joint["xyz"], joint["rpy"])
                jid = model.addJoint(
                    parent,
                    pin.JointModelRZ(),
                    placement,
                    str(joint["name"]),
                    np.array([lim["effort"][i]], dtype=float),
                    np.array([lim["velocity"][i]], dtype=float),
                    np.array([lim["position_min"][i]], dtype=float),
                    np.array([lim["position_max"][i]], dtype=float),
                )
                link = desc["links"][joint["child"]]
                t = link["inertia"]
                tensor = np.array(
                    [
                        [t["ixx"], t["ixy"], t["ixz"]],
                        [t["ixy"], t["iyy"], t["iyz"]],
                        [t["ixz"], t["iyz"], t["izz"]],
                    ],
                    dtype=float,
                )
                rot = pin.rpy.rpyToMatrix(*[float(a) for a in link["inertia_rpy"]])
                inertia = pin.Inertia(float(link["mass"]), np.asarray(link["com"], dtype=float), rot @ tensor @ rot.T)
                model.appendBodyToJoint(jid, inertia, pin.SE3.Identity())
                prev_frame = model.addBodyFrame(str(joint["child"]), jid, pin.SE3.Identity(), prev_frame)
                parent = jid
                placement = pin.SE3.Identity()
            wrist3 = parent
            flange = _se3((0.0, 0.0, 0.0), desc["flange_rpy"])
            tool0 = flange * _se3((0.0, 0.0, 0.0), desc["tool0_rpy"])
            ft = _se3((0.0, 0.0, 0.0), desc["ft_frame_rpy"])
        except (KeyError, IndexError, TypeError, ValueError) as exc:
            raise ModelError(f"robot description is malformed: {exc!r}") from None
        tcp = tool0 * pin.SE3(np.eye(3), np.asarray(payload.tcp, dtype=float))
        for name, frame_placement in (("flange", flange), ("tool0", tool0), ("ft_frame", ft), ("tcp", tcp)):
            model.addFrame(pin.Frame(name, wrist3, prev_frame, frame_placement, pin.FrameType.OP_FRAME))
        if payload.mass > 0.0:
            body = pin.Inertia(
                float(payload.mass), np.asarray(payload.com, dtype=float), np.diag(np.asarray(payload.inertia, float))
            )
            model.appendBodyToJoint(wrist3, body, tool0)
        return model

    # ----------------------------------------------------------------- checks

    @staticmethod
    def check_q(q: ArrayLike, name: str = "q") -> Array:
        """Return q as a finite float vector of six joint positions [rad], else raise ModelError."""
        try:
            arr = np.asarray(q, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            raise ModelError(f"{name} must be six joint positions in rad (got {q!r})") from None
        if arr.size != 6:
            raise ModelError(f"{name} needs six joint values (UR5e), got {arr.size}")
        if not np.all(np.isfinite(arr)):
            raise ModelError(f"{name} must be finite (got {arr.tolist()})")
        return arr

    # ------------------------------------------------------------- kinematics

    def frame_pose(self, q: ArrayLike, frame: str = "tcp") -> pin.SE3:
        """Pose of ``frame`` (tcp, tool0, flange, ft_frame or a link) in base_link."""
        qv = self.check_q(q)
        if not self.model.existFrame(frame):
            raise ModelError(f"unknown frame {frame!r}")
        pin.framesForwardKinematics(self.model, self.data, qv)
        return pin.SE3(self.data.oMf[self.model.getFrameId(frame)])

    def tcp_position(self, q: ArrayLike) -> Array:
        """TCP position [m] in base_link."""
        return np.asarray(self.frame_pose(q, "tcp").translation, dtype=float).copy()

    def jacobian(self, q: ArrayLike) -> Array:
        """6x6 TCP Jacobian, [v; omega] in world axes at the TCP (LOCAL_WORLD_ALIGNED)."""
        qv = self.check_q(q)
        pin.computeJointJacobians(self.model, self.data, qv)
        pin.updateFramePlacements(self.model, self.data)
        return np.asarray(
            pin.getFrameJacobian(self.model, self.data, self.tcp_frame, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        ).copy()

    def mass_matrix(self, q: ArrayLike) -> Array:
        """Joint-space inertia M(q) [kg m^2] (CRBA), symmetric 6x6."""
        qv = self.check_q(q)
        return self._crba(qv)

    def _crba(self, qv: Array) -> Array:
        # Pinocchio's CRBA fills the upper triangle only.
        m = np.asarray(pin.crba(self.model, self.data, qv), dtype=float)
        return np.asarray(np.triu(m) + np.triu(m, 1).T, dtype=float)

    def gravity_torque(self, q: ArrayLike) -> Array:
        """Joint torques [N m] holding the arm and payload against gravity at q."""
        qv = self.check_q(q)
        return np.asarray(pin.computeGeneralizedGravity(self.model, self.data, qv), dtype=float).copy()

    def tcp_velocity(self, q: ArrayLike, dq: ArrayLike) -> Array:
        """TCP twist [v; omega] [m/s, rad/s] in world axes from joint velocities dq [rad/s]."""
        dqv = self.check_q(dq, "joint velocities")
        return self.jacobian(q) @ dqv

    def state(self, q: ArrayLike) -> RobotState:
        """Everything the impulse model needs at q, computed in one pass."""
        qv = self.check_q(q)
        pin.computeJointJacobians(self.model, self.data, qv)
        pin.updateFramePlacements(self.model, self.data)
        jac = np.asarray(
            pin.getFrameJacobian(self.model, self.data, self.tcp_frame, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        ).copy()
        oMf = self.data.oMf[self.tcp_frame]
        mass = self._crba(qv)
        mobility = mobility_from(jac, mass)
        sv = np.linalg.svd(jac, compute_uv=False)
        w = float(abs(np.linalg.det(jac)))
        return RobotState(
            q=qv,
            tcp_rotation=np.asarray(oMf.rotation, dtype=float).copy(),
            tcp_position=np.asarray(oMf.translation, dtype=float).copy(),
            jacobian=jac,
            mass_matrix=mass,
            mobility=mobility,
            manipulability=w,
            singular_values=sv,
            near_singular=w < self.near_singular_manipulability,
        )

    def mobility(self, q: ArrayLike) -> Array:
        """Lambda_r^-1 = J M^-1 J^T at the TCP (eq 8), symmetric positive semi-definite 6x6."""
        return self.state(q).mobility

    def manipulability(self, q: ArrayLike) -> float:
        """Manipulability w = |det J| of the 6x6 TCP Jacobian (paper section IV.B)."""
        return float(abs(np.linalg.det(self.jacobian(q))))

    # ---------------------------------------------------------------- DH / IK

    def dh_tool0(self, q: ArrayLike) -> pin.SE3:
        """tool0 pose in base_link from UR's DH table (independent cross-check of the model)."""
        qv = self.check_q(q)
        dh = self.description["dh"]
        t = self._base_in_world
        for i in range(6):
            t = t * _dh_transform(qv[i], dh["d"][i], dh["a"][i], dh["alpha"][i])
        return pin.SE3(t)

    def ik(
        self,
        rotation: ArrayLike,
        position: ArrayLike,
        *,
        frame: str = "tcp",
        reference: ArrayLike | None = None,
        tol: float = 1e-10,
    ) -> list[IKSolution]:
        """All inverse-kinematics solutions for a pose of ``frame`` ("tcp" or "tool0") in base_link.

        Closed-form UR solution (up to 8 branches) on the DH model, each polished by
        Newton steps on the Pinocchio model to ``tol`` and verified by forward
        kinematics. Sorted by distance to ``reference`` (default: the first joint
        values 0) so ``[0]`` is the branch nearest a known configuration. Raises
        ModelError if the pose is unreachable.
        """
        goal, raw = self._analytic(rotation, position, frame)
        sols: list[IKSolution] = []
        for branch, qs in raw:
            q = self._polish(qs, goal, tol)
            if q is None:
                continue
            if any(np.allclose(_wrap(q - s.q), 0.0, atol=1e-7) for s in sols):
                continue
            sols.append(IKSolution(q=q, branch=branch))
        if not sols:
            raise self._unreachable(goal, frame, position)
        ref = np.zeros(6) if reference is None else self.check_q(reference, "IK reference")
        sols.sort(key=lambda s: float(np.linalg.norm(_wrap(s.q - ref))))
        return sols

    def ik_nearest(
        self, rotation: ArrayLike, position: ArrayLike, reference: ArrayLike, *, frame: str = "tcp", tol: float = 1e-10
    ) -> IKSolution:
        """The IK solution nearest ``reference`` (joint-space distance, angles wrapped).

        Faster than :meth:`ik` for scans: only the nearest analytic branch is polished
        (the next one if that fails).
        """
        ref = self.check_q(reference, "IK reference")
        goal, raw = self._analytic(rotation, position, frame)
        raw.sort(key=lambda bq: float(np.linalg.norm(_wrap(bq[1] - ref))))
        for branch, qs in raw:
            q = self._polish(qs, goal, tol)
            if q is not None:
                return IKSolution(q=q, branch=branch)
        raise self._unreachable(goal, frame, position)

    def _analytic(
        self, rotation: ArrayLike, position: ArrayLike, frame: str
    ) -> tuple[pin.SE3, list[tuple[str, Array]]]:
        rot = np.asarray(rotation, dtype=float).reshape(3, 3)
        pos = vector("target position", position)
        if not np.all(np.isfinite(rot)) or abs(np.linalg.det(rot) - 1.0) > 1e-6:
            raise ModelError("target rotation must be a proper rotation matrix")
        target = pin.SE3(rot, pos)
        if frame == "tcp":
            goal = target * self._tcp_offset.inverse()
        elif frame == "tool0":
            goal = target
        else:
            raise ModelError(f"IK frame must be 'tcp' or 'tool0' (got {frame!r})")
        # The DH chain ends at tool0; its base is `base` (pi about z from base_link).
        t06 = (self._base_in_world.inverse() * goal).homogeneous
        dh = self.description["dh"]
        return goal, _ur_analytic_ik(t06, dh["d"], dh["a"])

    @staticmethod
    def _unreachable(goal: pin.SE3, frame: str, position: ArrayLike) -> ModelError:
        pos = np.round(np.asarray(position, dtype=float), 4).tolist()
        return ModelError(f"pose unreachable for the UR5e: {frame} at {pos} m (no inverse-kinematics solution)")

    def _polish(self, q0: Array, goal: pin.SE3, tol: float) -> Array | None:
        q = _wrap(np.asarray(q0, dtype=float))
        for _ in range(20):
            pin.framesForwardKinematics(self.model, self.data, q)
            current = self.data.oMf[self.tool0_frame]
            err = pin.log6(current.actInv(goal)).vector  # in tool0 local frame
            if float(np.linalg.norm(err)) < tol:
                return _fit_limits(q, self.position_min, self.position_max)
            pin.computeJointJacobians(self.model, self.data, q)
            jac = pin.getFrameJacobian(self.model, self.data, self.tool0_frame, pin.ReferenceFrame.LOCAL)
            try:
                step = np.linalg.solve(jac, err)
            except np.linalg.LinAlgError:
                step = np.linalg.lstsq(jac, err, rcond=None)[0]
            q = q + step
        pin.framesForwardKinematics(self.model, self.data, q)
        err = pin.log6(self.data.oMf[self.tool0_frame].actInv(goal)).vector
        return _fit_limits(q, self.position_min, self.position_max) if float(np.linalg.norm(err)) < 1e-8 else None


@dataclass(frozen=True)
class IKSolution:
    """One inverse-kinematics solution: joint positions [rad] and its branch labels."""

    q: Array
    branch: str  # "shoulder_<left|right>/elbow_<up|down>/wrist_<a|b>" of the analytic solution


def mobility_from(jacobian: Array, mass_matrix: Array) -> Array:
    """Lambda_r^-1 = J M^-1 J^T (eq 8), symmetrised; M solved, never inverted explicitly."""
    x = np.linalg.solve(mass_matrix, jacobian.T)
    lam_inv = jacobian @ x
    return 0.5 * (lam_inv + lam_inv.T)


def _dh_transform(theta: float, d: float, a: float, alpha: float) -> pin.SE3:
    ct, st = math.cos(theta), math.sin(theta)
    ca, sa = math.cos(alpha), math.sin(alpha)
    rot = np.array([[ct, -st * ca, st * sa], [st, ct * ca, -ct * sa], [0.0, sa, ca]])
    return pin.SE3(rot, np.array([a * ct, a * st, d]))


def _wrap(q: Array) -> Array:
    return np.asarray((q + np.pi) % (2.0 * np.pi) - np.pi, dtype=float)


def _fit_limits(q: Array, qmin: Array, qmax: Array) -> Array | None:
    """Wrap each angle into [-pi, pi); reject if outside the joint limits (elbow +-pi)."""
    out = _wrap(q)
    if np.any(out < qmin - 1e-9) or np.any(out > qmax + 1e-9):
        return None
    return out


def _ur_analytic_ik(t06: Array, d: Sequence[float], a: Sequence[float]) -> list[tuple[str, Array]]:
    """Closed-form IK of a UR arm on its DH model (Hawkins 2013). Returns (branch, q) pairs.

    ``t06`` is the 4x4 pose of the DH end frame (tool0) in the DH base frame.
    Near-degenerate branches (wrist singular, out of reach) are skipped.
    """
    d1, d4, d5, d6 = float(d[0]), float(d[3]), float(d[4]), float(d[5])
    a2, a3 = float(a[1]), float(a[2])
    out: list[tuple[str, Array]] = []
    p06 = t06[:3, 3]
    p05 = p06 - d6 * t06[:3, 2]
    r05 = math.hypot(p05[0], p05[1])
    if r05 < abs(d4):
        return out
    phi = math.atan2(p05[1], p05[0])
    psi = math.acos(max(-1.0, min(1.0, d4 / r05)))
    t60 = np.linalg.inv(t06)
    for s_sh, sh in ((1.0, "left"), (-1.0, "right")):
        th1 = phi + s_sh * psi + math.pi / 2.0
        s1, c1 = math.sin(th1), math.cos(th1)
        c5 = (p06[0] * s1 - p06[1] * c1 - d4) / d6
        if abs(c5) > 1.0 + 1e-9:
            continue
        c5 = max(-1.0, min(1.0, c5))
        for s_wr, wr in ((1.0, "a"), (-1.0, "b")):
            th5 = s_wr * math.acos(c5)
            s5 = math.sin(th5)
            if abs(s5) < 1e-9:
                th6 = 0.0  # wrist singular: theta6 free, pick 0 and let Newton fix the rest
            else:
                th6 = math.atan2(
                    (-t60[1, 0] * s1 + t60[1, 1] * c1) / s5,
                    (t60[0, 0] * s1 - t60[0, 1] * c1) / s5,
                )
            t01 = _dh_transform(th1, d1, 0.0, math.pi / 2.0).homogeneous
            t45 = _dh_transform(th5, d5, 0.0, -math.pi / 2.0).homogeneous
            t56 = _dh_transform(th6, d6, 0.0, 0.0).homogeneous
            t14 = np.linalg.inv(t01) @ t06 @ np.linalg.inv(t45 @ t56)
            px, pz = t14[0, 3], t14[1, 3]
            # In frame 1 the planar chain (joints 2-4) acts in the x-y plane of frame 1;
            # wrist_1's offset d4 lies along z1.
            rr = math.hypot(px, pz)
            c3 = (rr * rr - a2 * a2 - a3 * a3) / (2.0 * a2 * a3)
            if abs(c3) > 1.0 + 1e-9:
                continue
            c3 = max(-1.0, min(1.0, c3))
            for s_el, el in ((1.0, "up"), (-1.0, "down")):
                th3 = s_el * math.acos(c3)
                th2 = math.atan2(pz, px) - math.atan2(a3 * math.sin(th3), a2 + a3 * math.cos(th3))
                t12 = _dh_transform(th2, 0.0, a2, 0.0).homogeneous
                t23 = _dh_transform(th3, 0.0, a3, 0.0).homogeneous
                t34 = np.linalg.inv(t12 @ t23) @ t14
                th4 = math.atan2(t34[1, 0], t34[0, 0])
                out.append(
                    (f"shoulder_{sh}/elbow_{el}/wrist_{wr}", np.array([th1, th2, th3, th4, th5, th6], dtype=float))
                )
    return out
