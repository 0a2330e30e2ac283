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
from dataclasses import dataclass
from functools import cached_property, lru_cache
from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from ..interface import JOINT_NAMES as JOINT_NAMES  # the driver's joint order
from .config import config_dir, load_config, load_yaml
from .errors import ModelError
from .ik import dh_transform, fit_limits, ur_analytic_ik, ur_branch_ik, wrap
from .validate import non_negative, vector

Array = NDArray[np.float64]

# Manipulability |det J| below which a configuration counts as near-singular. The
# UR5e reaches ~0.06 in its well-conditioned drilling poses; 1e-3 is about 2 % of that,
# where the smallest singular value of J has typically dropped below ~0.02.
NEAR_SINGULAR_MANIPULABILITY = 1e-3

_WORLD_AXES = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
_F64 = np.dtype(np.float64)
# Pinocchio's per-pose functions bound once (state(q) is the hot path of the scans and the twin)
_crba = pin.crba
_frame_jacobian = pin.computeFrameJacobian
_cholesky_decompose = pin.cholesky.decompose
_cholesky_minv = pin.cholesky.computeMinv
_NDARRAY, _isfinite, _new = np.ndarray, math.isfinite, object.__new__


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
    """Kinematic and dynamic quantities at one configuration (SI, world axes at the TCP).

    :meth:`UR5eModel.state` computes the Pinocchio results (TCP pose, J, M, mobility)
    with the state; the rest comes on first use: the TCP rotation and position (views of
    the pose) and the numpy reductions of J (manipulability, singular values, the
    near-singular flag).
    """

    q: Array
    """Joint positions [rad], chain order shoulder_pan ... wrist_3."""
    tcp_pose: Array
    """4x4 homogeneous pose of the TCP in base_link (translation in m)."""
    jacobian: Array
    """6x6 TCP Jacobian, [v; omega] rows, LOCAL_WORLD_ALIGNED (world axes at the TCP)."""
    mass_matrix: Array
    """Joint-space inertia M(q) [kg m^2] (CRBA, with payload), symmetric 6x6."""
    mobility: Array
    """Lambda_r^-1 = J M^-1 J^T (eq 8), 6x6, symmetric to rounding (M^-1 is exactly symmetric)."""
    near_singular_manipulability: float = NEAR_SINGULAR_MANIPULABILITY
    """|det J| below which :attr:`near_singular` is set."""

    @cached_property
    def tcp_rotation(self) -> Array:
        """3x3, TCP axes in base_link."""
        return self.tcp_pose[:3, :3]

    @cached_property
    def tcp_position(self) -> Array:
        """TCP position [m] in base_link."""
        return self.tcp_pose[:3, 3]

    @cached_property
    def manipulability(self) -> float:
        """|det J| of the 6x6 TCP Jacobian."""
        return float(abs(np.linalg.det(self.jacobian)))

    @cached_property
    def singular_values(self) -> Array:
        """Singular values of J, descending."""
        return np.asarray(np.linalg.svd(self.jacobian, compute_uv=False), dtype=float)

    @property
    def near_singular(self) -> bool:
        """Manipulability below the model's near-singular threshold."""
        return self.manipulability < self.near_singular_manipulability

    @property
    def tool_axis(self) -> Array:
        """Unit spindle axis = TCP z axis in base_link."""
        return self.tcp_rotation[:, 2].copy()


class UR5eModel:
    """UR5e + tool payload as a Pinocchio model (one ``Data`` per instance).

    ``description``: the kinematics, masses, inertias and limits (``config/ur5e.yaml``
    by default, read once per file version and shared: do not modify it).
    """

    def __init__(
        self,
        payload: Payload | None = None,
        description: dict[str, Any] | None = None,
        near_singular_manipulability: float = NEAR_SINGULAR_MANIPULABILITY,
    ) -> None:
        self.payload = payload if payload is not None else Payload()
        self.description = description if description is not None else _ur5e_description()
        self.near_singular_manipulability = float(near_singular_manipulability)
        self.model = self._build(self.description, self.payload)
        self.data = self.model.createData()
        self.tcp_frame = self.model.getFrameId("tcp")
        self.tool0_frame = self.model.getFrameId("tool0")
        # The TCP's entry in the Data's oMf (a reference): the frame Jacobian of state(q) updates it.
        self._tcp_pose = self.data.oMf[self.tcp_frame]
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
        if type(q) is np.ndarray and q.dtype is _F64 and q.shape == (6,) and math.isfinite(sum(q.tolist())):
            return q  # the per-pose fast path: a finite sum means six finite values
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
        return np.asarray(pin.computeFrameJacobian(self.model, self.data, qv, self.tcp_frame, _WORLD_AXES))

    def mass_matrix(self, q: ArrayLike) -> Array:
        """Joint-space inertia M(q) [kg m^2] (CRBA), symmetric 6x6."""
        qv = self.check_q(q)
        return self._crba(qv)

    def _crba(self, qv: Array) -> Array:
        # Pinocchio 4's binding returns the full symmetric M (its CRBA fills the upper
        # triangle, the binding mirrors it); test_robot checks the exact symmetry.
        return np.asarray(pin.crba(self.model, self.data, qv))

    def gravity_torque(self, q: ArrayLike) -> Array:
        """Joint torques [N m] holding the arm and payload against gravity at q."""
        qv = self.check_q(q)
        return np.asarray(pin.computeGeneralizedGravity(self.model, self.data, qv), dtype=float).copy()

    def tcp_velocity(self, q: ArrayLike, dq: ArrayLike) -> Array:
        """TCP twist [v; omega] [m/s, rad/s] in world axes from joint velocities dq [rad/s]."""
        dqv = self.check_q(dq, "joint velocities")
        return self.jacobian(q) @ dqv

    def state(self, q: ArrayLike) -> RobotState:
        """Everything the impulse model needs at q: TCP pose, J, M and the mobility (eq 8).

        Pinocchio does the work: CRBA for M, the TCP frame Jacobian (with the forward
        kinematics of the TCP), the Cholesky factors of M and M^-1 from them; numpy adds
        only J M^-1 J^T (two 6x6 products). M^-1 comes exactly symmetric, so the mobility is
        symmetric to rounding (~1e-16 of its largest entry); it is not symmetrised again (one
        more elementwise pass, a fifth of the call), and its users read one triangle
        (``eigh``) or quadratic forms.
        """
        # check_q's fast path inlined (its call is ~3 % of state(q)); anything else goes through check_q
        if type(q) is _NDARRAY and q.dtype is _F64 and q.shape == (6,) and _isfinite(sum(q.tolist())):
            qv: Array = q
        else:
            qv = self.check_q(q)
        model, data = self.model, self.data
        mass = _crba(model, data, qv)
        jac = _frame_jacobian(model, data, qv, self.tcp_frame, _WORLD_AXES)
        _cholesky_decompose(model, data)
        # The RobotState is filled here, not by its frozen dataclass __init__ (~0.4 us a field): the
        # per-pose path of the scans and the twin. What its cached properties add later goes in the same dict.
        st = _new(RobotState)
        d = st.__dict__
        d["q"] = qv
        d["tcp_pose"] = self._tcp_pose.homogeneous  # a copy: .rotation / .translation would view the Data
        d["jacobian"] = jac
        d["mass_matrix"] = mass
        d["mobility"] = jac.dot(_cholesky_minv(model, data)).dot(jac.T)  # ndarray.dot: no __array_function__
        d["near_singular_manipulability"] = self.near_singular_manipulability
        return st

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
            t = t * dh_transform(qv[i], dh["d"][i], dh["a"][i], dh["alpha"][i])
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
            if any(np.allclose(wrap(q - s.q), 0.0, atol=1e-7) for s in sols):
                continue
            sols.append(IKSolution(q=q, branch=branch))
        if not sols:
            raise self._unreachable(goal, frame, position)
        ref = np.zeros(6) if reference is None else self.check_q(reference, "IK reference")
        sols.sort(key=lambda s: float(np.linalg.norm(wrap(s.q - ref))))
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
        raw.sort(key=lambda bq: float(np.linalg.norm(wrap(bq[1] - ref))))
        for branch, qs in raw:
            q = self._polish(qs, goal, tol)
            if q is not None:
                return IKSolution(q=q, branch=branch)
        raise self._unreachable(goal, frame, position)

    def branch_of(self, q: ArrayLike) -> str:
        """The closed-form IK branch (``shoulder_<s>/elbow_<e>/wrist_<w>``) that configuration q lies on.

        Raises ModelError at a configuration no branch reproduces (a wrist or elbow
        singularity, where branches meet).
        """
        qv = wrap(self.check_q(q))
        pose = self.frame_pose(qv, "tool0")
        _, raw = self._analytic(pose.rotation, pose.translation, "tool0")
        on = sorted({branch for branch, qs in raw if float(np.max(np.abs(wrap(qs - qv)))) < 1e-6})
        if len(on) == 1:
            return on[0]
        where = f"branches {', '.join(on)} meet there" if on else "no branch reproduces it"
        raise ModelError(f"configuration {np.round(qv, 4).tolist()} lies on no single IK branch ({where}: singular)")

    def ik_on_branch(
        self, rotation: ArrayLike, positions: ArrayLike, branch: str, *, frame: str = "tcp", tol: float = 1e-10
    ) -> tuple[Array, NDArray[np.bool_]]:
        """IK on one branch for many positions of ``frame`` with one orientation: q (n, 6), reachable (n).

        Each seed is the closed-form solution of ``branch`` (no other branch is ever taken),
        polished as in :meth:`ik`; q is NaN where the branch does not reach the pose (out of
        reach, joint limits). The seeds are computed for all positions at once.
        """
        pos = np.asarray(positions, dtype=float).reshape(-1, 3)
        if not np.all(np.isfinite(pos)):
            raise ModelError("target positions must be finite")
        rot = np.asarray(self._analytic(rotation, np.zeros(3), frame)[0].rotation)  # checks rotation and frame
        offset = self._tcp_offset.translation if frame == "tcp" else np.zeros(3)
        goal_pos = pos - rot @ offset
        base = self._base_in_world
        t06 = np.zeros((pos.shape[0], 4, 4))
        t06[:, :3, :3] = base.rotation.T @ rot
        t06[:, :3, 3] = (goal_pos - base.translation) @ base.rotation
        t06[:, 3, 3] = 1.0
        dh = self.description["dh"]
        seeds, ok = ur_branch_ik(t06, dh["d"], dh["a"], branch)
        q = self._polish_many(seeds, ok, rot, goal_pos, tol)
        return q, ~np.isnan(q[:, 0])

    def _polish_many(self, seeds: Array, ok: NDArray[np.bool_], rot: Array, goal_pos: Array, tol: float) -> Array:
        """:meth:`_polish` for many seeds: the same Newton steps and the same check by forward kinematics.

        The one step that the DH/URDF rounding (~4e-10 here) calls for is solved for all
        poses in one stacked LAPACK call; a pose that needs more is left to :meth:`_polish`.
        """
        model, data, tool0, local = self.model, self.data, self.tool0_frame, pin.ReferenceFrame.LOCAL
        q = np.full_like(seeds, np.nan)
        q0 = wrap(seeds)
        todo: list[tuple[int, pin.SE3]] = []
        jacs: list[Array] = []
        errs: list[Array] = []
        for k in np.flatnonzero(ok).tolist():
            goal = pin.SE3(rot, goal_pos[k])
            pin.computeJointJacobians(model, data, q0[k])  # with the joint placements
            err = pin.log6(pin.updateFramePlacement(model, data, tool0).actInv(goal)).vector
            if math.sqrt(err.dot(err)) < tol:  # == np.linalg.norm(err) < tol, as in _polish
                q[k] = q0[k]
                continue
            jacs.append(pin.getFrameJacobian(model, data, tool0, local))
            errs.append(err)
            todo.append((k, goal))
        if todo:
            try:
                steps = np.linalg.solve(np.array(jacs), np.array(errs)[:, :, None])[:, :, 0]
            except np.linalg.LinAlgError:  # a singular Jacobian: _polish takes its lstsq path
                steps = np.full((len(todo), 6), np.nan)
            q1s = q0[[k for k, _ in todo]] + steps
            for (k, goal), q1 in zip(todo, q1s, strict=True):
                pin.forwardKinematics(model, data, q1)
                err = pin.log6(pin.updateFramePlacement(model, data, tool0).actInv(goal)).vector
                if math.sqrt(err.dot(err)) < tol:
                    q[k] = q1
                else:
                    polished = self._polish(seeds[k], goal, tol)
                    q[k] = np.nan if polished is None else polished
        return _fit_limits_many(q, self.position_min, self.position_max)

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
        return goal, ur_analytic_ik(t06, dh["d"], dh["a"])

    @staticmethod
    def _unreachable(goal: pin.SE3, frame: str, position: ArrayLike) -> ModelError:
        pos = np.round(np.asarray(position, dtype=float), 4).tolist()
        return ModelError(f"pose unreachable for the UR5e: {frame} at {pos} m (no inverse-kinematics solution)")

    def _polish(self, q0: Array, goal: pin.SE3, tol: float) -> Array | None:
        q = wrap(np.asarray(q0, dtype=float))
        for _ in range(20):
            pin.framesForwardKinematics(self.model, self.data, q)
            current = self.data.oMf[self.tool0_frame]
            err = pin.log6(current.actInv(goal)).vector  # in tool0 local frame
            if float(np.linalg.norm(err)) < tol:
                return fit_limits(q, self.position_min, self.position_max)
            pin.computeJointJacobians(self.model, self.data, q)
            jac = pin.getFrameJacobian(self.model, self.data, self.tool0_frame, pin.ReferenceFrame.LOCAL)
            try:
                step = np.linalg.solve(jac, err)
            except np.linalg.LinAlgError:
                step = np.linalg.lstsq(jac, err, rcond=None)[0]
            q = q + step
        pin.framesForwardKinematics(self.model, self.data, q)
        err = pin.log6(self.data.oMf[self.tool0_frame].actInv(goal)).vector
        return fit_limits(q, self.position_min, self.position_max) if float(np.linalg.norm(err)) < 1e-8 else None


@dataclass(frozen=True)
class IKSolution:
    """One inverse-kinematics solution: joint positions [rad] and its branch labels."""

    q: Array
    branch: str  # "shoulder_<left|right>/elbow_<up|down>/wrist_<a|b>" of the analytic solution


def _ur5e_description() -> dict[str, Any]:
    """``config/ur5e.yaml``, read once per version of the file (path, mtime, size): shared by the models, read-only.

    ``analyze`` builds a model per run (~5 ms of YAML each otherwise); a file that cannot
    be looked at is left to :func:`load_config`, which says what is wrong.
    """
    try:
        path = config_dir() / "ur5e.yaml"
        stat = path.stat()
    except (OSError, ModelError):
        return load_config("ur5e")
    return _read_description(str(path), stat.st_mtime_ns, stat.st_size)


@lru_cache(maxsize=4)
def _read_description(path: str, mtime_ns: int, size: int) -> dict[str, Any]:
    return load_yaml(path)


def _fit_limits_many(q: Array, qmin: Array, qmax: Array) -> Array:
    """:func:`fit_limits` row by row: rows outside the joint limits (or NaN) become NaN."""
    out = wrap(q)
    bad = np.any(out < qmin - 1e-9, axis=1) | np.any(out > qmax + 1e-9, axis=1) | np.isnan(out).any(axis=1)
    out[bad] = np.nan
    return out


def mobility_from(jacobian: Array, mass_matrix: Array) -> Array:
    """Lambda_r^-1 = J M^-1 J^T (eq 8), symmetrised; M solved, never inverted explicitly."""
    x = np.linalg.solve(mass_matrix, jacobian.T)
    lam_inv = jacobian @ x
    return 0.5 * (lam_inv + lam_inv.T)
