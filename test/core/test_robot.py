"""UR5e model: forward kinematics against UR's DH table, Jacobian, inertia, mobility, IK."""

from __future__ import annotations

from typing import TypedDict

import numpy as np
import pinocchio as pin
import pytest

from ur5e_impulse_twin.core.errors import ModelError
from ur5e_impulse_twin.core.robot import JOINT_NAMES, Payload, UR5eModel, default_payload

HOME = np.array([0.0, -1.7, 1.9, -1.77, -np.pi / 2, 0.0])


@pytest.fixture(scope="module")
def bare() -> UR5eModel:
    return UR5eModel(Payload())


@pytest.fixture(scope="module")
def tooled() -> UR5eModel:
    return UR5eModel(default_payload())


def random_q(rng: np.random.Generator, n: int) -> np.ndarray:
    q = rng.uniform(-np.pi, np.pi, size=(n, 6))
    q[:, 2] = rng.uniform(-3.0, 3.0, size=n)
    return q


def dh_reference(q: np.ndarray) -> np.ndarray:
    """tool0 in base_link from UR's DH table, written out independently of the package."""
    a = [0.0, -0.425, -0.3922, 0.0, 0.0, 0.0]
    d = [0.1625, 0.0, 0.0, 0.1333, 0.0997, 0.0996]
    alpha = [np.pi / 2, 0.0, 0.0, np.pi / 2, -np.pi / 2, 0.0]
    t = np.diag([-1.0, -1.0, 1.0, 1.0])  # base_link -> base: pi about z
    for i in range(6):
        ct, st, ca, sa = np.cos(q[i]), np.sin(q[i]), np.cos(alpha[i]), np.sin(alpha[i])
        t = t @ np.array(
            [[ct, -st * ca, st * sa, a[i] * ct], [st, ct * ca, -ct * sa, a[i] * st], [0, sa, ca, d[i]], [0, 0, 0, 1]]
        )
    return t


def test_joint_names_in_chain_order(bare: UR5eModel) -> None:
    assert tuple(bare.model.names[1:]) == JOINT_NAMES
    assert bare.model.nq == 6 and bare.model.nv == 6


def test_forward_kinematics_matches_ur_dh_table(bare: UR5eModel, tooled: UR5eModel) -> None:
    rng = np.random.default_rng(7)
    for q in random_q(rng, 300):
        ref = dh_reference(q)
        for model in (bare, tooled):
            pose = model.frame_pose(q, "tool0")
            assert np.linalg.norm(pose.translation - ref[:3, 3]) < 1e-6
            assert np.allclose(pose.rotation, ref[:3, :3], atol=1e-6)


def test_tcp_is_tool0_translated_by_the_offset(tooled: UR5eModel) -> None:
    rng = np.random.default_rng(3)
    for q in random_q(rng, 20):
        tool0 = tooled.frame_pose(q, "tool0")
        tcp = tooled.frame_pose(q, "tcp")
        assert np.allclose(tcp.rotation, tool0.rotation)
        assert np.allclose(tcp.translation, tool0.translation + tool0.rotation @ np.array(tooled.payload.tcp))


def test_home_pose_points_the_tool_down(tooled: UR5eModel) -> None:
    st = tooled.state(HOME)
    assert st.tool_axis[2] < -0.999
    assert 0.3 < st.tcp_position[0] < 0.6
    assert 0.1 < st.tcp_position[2] < 0.3


def test_jacobian_is_world_aligned_tcp_twist(tooled: UR5eModel) -> None:
    rng = np.random.default_rng(11)
    for q in random_q(rng, 10):
        jac = tooled.jacobian(q)
        h = 1e-7
        for k in range(6):
            dq = np.zeros(6)
            dq[k] = h
            p0, p1 = tooled.frame_pose(q - dq, "tcp"), tooled.frame_pose(q + dq, "tcp")
            v = (p1.translation - p0.translation) / (2 * h)
            w = pin.log3(p1.rotation @ p0.rotation.T) / (2 * h)
            assert np.allclose(jac[:3, k], v, atol=1e-6)
            assert np.allclose(jac[3:, k], w, atol=1e-6)


def test_mass_matrix_symmetric_positive_definite_and_payload_adds_inertia(bare: UR5eModel, tooled: UR5eModel) -> None:
    rng = np.random.default_rng(5)
    for q in random_q(rng, 30):
        m0, m1 = bare.mass_matrix(q), tooled.mass_matrix(q)
        for m in (m0, m1):
            assert np.allclose(m, m.T, atol=1e-14)
            assert np.linalg.eigvalsh(m)[0] > 0.0
        # A payload can only add kinetic energy: M1 - M0 is positive semi-definite.
        assert np.linalg.eigvalsh(m1 - m0)[0] > -1e-12
        assert np.trace(m1) > np.trace(m0)


def test_gravity_torque_is_the_gradient_of_potential_energy(bare: UR5eModel, tooled: UR5eModel) -> None:
    rng = np.random.default_rng(9)
    h = 1e-6
    for q in random_q(rng, 5):
        for model in (bare, tooled):
            grad = np.zeros(6)
            for k in range(6):
                dq = np.zeros(6)
                dq[k] = h
                up = pin.computePotentialEnergy(model.model, model.data, q + dq)
                down = pin.computePotentialEnergy(model.model, model.data, q - dq)
                grad[k] = (up - down) / (2 * h)
            assert np.allclose(model.gravity_torque(q), grad, atol=1e-5)
        assert abs(bare.gravity_torque(q)[0]) < 1e-9  # shoulder_pan axis is vertical
    # The payload's share is its weight at its CoM: tau = J_com^T m g.
    pose = tooled.frame_pose(HOME, "tool0")
    com = pose.translation + pose.rotation @ np.array(tooled.payload.com)
    h = 1e-6
    dtau = tooled.gravity_torque(HOME) - bare.gravity_torque(HOME)
    for k in range(6):
        dq = np.zeros(6)
        dq[k] = h
        p1 = tooled.frame_pose(HOME + dq, "tool0")
        p0 = tooled.frame_pose(HOME - dq, "tool0")
        dz = (
            (p1.translation + p1.rotation @ np.array(tooled.payload.com))[2]
            - (p0.translation + p0.rotation @ np.array(tooled.payload.com))[2]
        ) / (2 * h)
        assert dtau[k] == pytest.approx(tooled.payload.mass * 9.81 * dz, abs=1e-4)
    assert com[2] < pose.translation[2]  # the spindle hangs below the flange at HOME


def test_mobility_symmetric_positive_definite_away_from_singularities(tooled: UR5eModel) -> None:
    rng = np.random.default_rng(13)
    checked = 0
    for q in random_q(rng, 200):
        st = tooled.state(q)
        lam = st.mobility
        assert np.allclose(lam, lam.T, atol=1e-12)
        if st.near_singular:
            continue
        checked += 1
        assert np.linalg.eigvalsh(lam)[0] > 0.0
        # eq 8: J M^-1 J^T exactly
        assert np.allclose(lam, st.jacobian @ np.linalg.inv(st.mass_matrix) @ st.jacobian.T, atol=1e-9)
    assert checked > 150


@pytest.mark.parametrize(("joint", "name"), [(4, "wrist"), (2, "elbow")])
def test_singularities_are_flagged_and_mobility_degenerates(tooled: UR5eModel, joint: int, name: str) -> None:
    conds = []
    for eps in (1e-1, 1e-3, 1e-5):
        q = HOME.copy()
        q[joint] = eps
        st = tooled.state(q)
        conds.append(np.linalg.cond(st.mobility))
        assert st.near_singular == (eps < 1e-2), name
    # The mobility loses rank: its condition number grows without bound toward the singularity.
    assert conds[0] < conds[1] < conds[2]
    assert conds[2] > 1e8


def test_manipulability_is_abs_det_j(tooled: UR5eModel) -> None:
    st = tooled.state(HOME)
    assert st.manipulability == pytest.approx(abs(np.linalg.det(st.jacobian)))
    assert st.manipulability == pytest.approx(float(np.prod(st.singular_values)))


def test_ik_all_branches_reproduce_the_pose(tooled: UR5eModel) -> None:
    rng = np.random.default_rng(17)
    counts = []
    for q in random_q(rng, 60):
        target = tooled.frame_pose(q, "tcp")
        sols = tooled.ik(target.rotation, target.translation, reference=q)
        counts.append(len(sols))
        assert np.allclose(np.angle(np.exp(1j * (sols[0].q - q))), 0.0, atol=1e-6)  # nearest = the original
        for s in sols:
            pose = tooled.frame_pose(s.q, "tcp")
            assert np.linalg.norm(pose.translation - target.translation) < 1e-9
            assert np.allclose(pose.rotation, target.rotation, atol=1e-9)
    assert max(counts) == 8  # a generic reachable pose has all eight UR branches


def test_ik_nearest_and_tool0_frame(tooled: UR5eModel) -> None:
    pose = tooled.frame_pose(HOME, "tool0")
    sol = tooled.ik_nearest(pose.rotation, pose.translation, HOME, frame="tool0")
    assert np.allclose(sol.q, HOME, atol=1e-8)
    assert sol.branch.count("/") == 2


def test_ik_unreachable_and_bad_targets(tooled: UR5eModel) -> None:
    with pytest.raises(ModelError, match="unreachable"):
        tooled.ik(np.eye(3), (2.0, 0.0, 0.5))
    with pytest.raises(ModelError, match="rotation"):
        tooled.ik(np.eye(3) * 2.0, (0.4, 0.0, 0.2))
    with pytest.raises(ModelError, match="frame"):
        tooled.ik(np.eye(3), (0.4, 0.0, 0.2), frame="flange")


@pytest.mark.parametrize(
    ("q", "match"),
    [([0.0] * 5, "six joint values"), ([0.0] * 7, "six joint values"), ([0, 0, 0, np.nan, 0, 0], "finite")],
)
def test_bad_configuration_is_refused(tooled: UR5eModel, q: list[float], match: str) -> None:
    with pytest.raises(ModelError, match=match):
        tooled.state(q)


class PayloadFields(TypedDict, total=False):
    """Some of ``Payload``'s fields, as keyword arguments."""

    mass: float
    com: tuple[float, float, float]
    inertia: tuple[float, float, float]
    tcp: tuple[float, float, float]


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"mass": -1.0}, "tool mass"),
        ({"mass": 1.0, "inertia": (1.0, 0.1, 0.1)}, "triangle"),
        ({"mass": 1.0, "inertia": (-1.0, 1.0, 1.0)}, "tool inertia"),
        ({"mass": 0.0, "inertia": (1.0, 1.0, 1.0)}, "0 when the tool mass is 0"),
        ({"tcp": (0.0, np.inf, 0.0)}, "TCP offset"),
    ],
)
def test_bad_payload_is_refused(kwargs: PayloadFields, match: str) -> None:
    with pytest.raises(ModelError, match=match):
        Payload(**kwargs)


def test_models_do_not_share_pinocchio_data() -> None:
    a, b = UR5eModel(Payload()), UR5eModel(Payload())
    assert a.data is not b.data
    a.state(HOME)
    pb = b.frame_pose(np.zeros(6), "tool0").translation
    assert not np.allclose(pb, a.frame_pose(HOME, "tool0").translation)


# ------------------------------------------------- the fast per-pose path (issue 13)

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


def blockwise_error(a: np.ndarray, b: np.ndarray) -> float:
    """Largest |a - b| in each 3x3 block (U, V, V^T, W) relative to that block of b's largest entry."""
    return max(
        float(np.abs(a[i : i + 3, j : j + 3] - b[i : i + 3, j : j + 3]).max() / np.abs(b[i : i + 3, j : j + 3]).max())
        for i in (0, 3)
        for j in (0, 3)
    )


def plain_state(model: UR5eModel, data: pin.Data, q: np.ndarray) -> tuple[np.ndarray, ...]:
    """M, J, TCP pose, Lambda_r^-1 by the same Pinocchio calls and products as state(q), on a Data of its own."""
    m = pin.crba(model.model, data, q)
    jac = pin.computeFrameJacobian(model.model, data, q, model.tcp_frame, LWA)
    pin.cholesky.decompose(model.model, data)
    lam = np.dot(np.dot(jac, pin.cholesky.computeMinv(model.model, data)), jac.T)
    return m, jac, data.oMf[model.tcp_frame].homogeneous, lam


def test_state_matches_the_straightforward_computation(bare: UR5eModel, tooled: UR5eModel) -> None:
    """state(q) against M by CRBA, J by computeJointJacobians, Lambda_r^-1 = J (M \\ J^T), at 1e-12.

    And bit for bit against the same Pinocchio calls on a Data of its own: state(q) shares nothing
    between poses. The mobility is not symmetrised: M^-1 comes exactly symmetric from Pinocchio, and
    J M^-1 J^T is symmetric to rounding.
    """
    rng = np.random.default_rng(21)
    for model in (bare, tooled):
        ref_data = model.model.createData()
        plain_data = model.model.createData()
        for q in random_q(rng, 400):
            st = model.state(q)
            plain = plain_state(model, plain_data, q)
            for name, value in zip(("mass_matrix", "jacobian", "tcp_pose", "mobility"), plain, strict=True):
                assert np.array_equal(getattr(st, name), value), name
            m = np.asarray(pin.crba(model.model, ref_data, q))
            m = np.triu(m) + np.triu(m, 1).T
            pin.computeJointJacobians(model.model, ref_data, q)
            pin.updateFramePlacements(model.model, ref_data)
            jac = np.asarray(pin.getFrameJacobian(model.model, ref_data, model.tcp_frame, LWA))
            lam = jac @ np.linalg.solve(m, jac.T)
            lam = 0.5 * (lam + lam.T)
            pose = ref_data.oMf[model.tcp_frame]
            assert np.abs(st.mass_matrix - m).max() <= 1e-12 * np.abs(m).max()
            assert np.abs(st.jacobian - jac).max() <= 1e-12 * np.abs(jac).max()
            assert np.abs(st.tcp_rotation - pose.rotation).max() <= 1e-12
            assert np.abs(st.tcp_position - pose.translation).max() <= 1e-12 * np.abs(pose.translation).max()
            assert blockwise_error(st.mobility, lam) <= 1e-12
            assert np.abs(st.mobility - st.mobility.T).max() <= 4 * np.finfo(float).eps * np.abs(st.mobility).max()
            w = abs(np.linalg.det(jac))
            assert st.manipulability == pytest.approx(w, rel=1e-12, abs=1e-15)
            assert np.allclose(st.singular_values, np.linalg.svd(jac, compute_uv=False), rtol=1e-12, atol=1e-14)
            assert st.near_singular == (st.manipulability < model.near_singular_manipulability)


def test_crba_returns_the_full_symmetric_matrix(tooled: UR5eModel) -> None:
    """The fast path takes Pinocchio 4's M as is: it must be exactly symmetric (not upper-triangular)."""
    rng = np.random.default_rng(22)
    for q in random_q(rng, 50):
        m = tooled.mass_matrix(q)
        assert np.array_equal(m, m.T)
        assert np.abs(np.tril(m, -1)).max() > 0.0


def test_state_does_not_alias_the_pinocchio_data(tooled: UR5eModel) -> None:
    a = tooled.state(HOME)
    copies = {
        k: np.array(getattr(a, k))
        for k in ("mass_matrix", "jacobian", "mobility", "tcp_pose", "tcp_position", "tcp_rotation")
    }
    tooled.state(HOME + 0.3)
    tooled.frame_pose(np.zeros(6))
    for k, v in copies.items():
        assert np.array_equal(getattr(a, k), v), k


def test_check_q_fast_path_edges(tooled: UR5eModel) -> None:
    huge = np.full(6, 1e308)  # finite, but their sum overflows: the exact check must accept them
    assert np.array_equal(tooled.check_q(huge), huge)
    assert tooled.check_q([0, 0, 0, 0, 0, 1]).dtype == np.float64
    assert tooled.check_q(np.arange(12.0)[::2]).shape == (6,)
    for bad in (np.array([0, 0, np.inf, 0, 0, 0.0]), np.array([0, 0, -np.inf, np.inf, 0, 0.0])):
        with pytest.raises(ModelError, match="finite"):
            tooled.state(bad)


# ------------------------------------------------------------------ IK branches


def test_branch_of_names_each_ik_solution(tooled: UR5eModel) -> None:
    assert tooled.branch_of(HOME) == "shoulder_left/elbow_up/wrist_b"
    rng = np.random.default_rng(23)
    for q in random_q(rng, 20):
        target = tooled.frame_pose(q, "tcp")
        for s in tooled.ik(target.rotation, target.translation, reference=q):
            assert tooled.branch_of(s.q) == s.branch
    with pytest.raises(ModelError, match="no single IK branch"):
        tooled.branch_of(np.array([0.0, -1.7, 1.9, -1.77, 0.0, 0.0]))  # wrist singular: wrist_a meets wrist_b


def test_ik_on_branch_agrees_with_ik_and_never_switches(tooled: UR5eModel) -> None:
    rng = np.random.default_rng(24)
    for q in random_q(rng, 15):
        target = tooled.frame_pose(q, "tcp")
        sols = {s.branch: s.q for s in tooled.ik(target.rotation, target.translation)}
        for branch in ("shoulder_left/elbow_up/wrist_b", "shoulder_right/elbow_down/wrist_a"):
            qs, ok = tooled.ik_on_branch(target.rotation, [target.translation, (5.0, 0.0, 0.0)], branch)
            assert not ok[1] and np.isnan(qs[1]).all()  # out of reach: NaN, never another branch
            assert ok[0] == (branch in sols)
            if ok[0]:
                assert np.allclose(qs[0], sols[branch], atol=1e-9)
                assert tooled.branch_of(qs[0]) == branch
    pose = tooled.frame_pose(HOME, "tool0")
    qs, ok = tooled.ik_on_branch(pose.rotation, pose.translation, tooled.branch_of(HOME), frame="tool0")
    assert ok.all() and np.allclose(qs[0], HOME, atol=1e-9)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"branch": "shoulder_up/elbow_up/wrist_a"}, "IK branch"),
        ({"rotation": np.eye(3) * 2.0}, "rotation"),
        ({"frame": "flange"}, "frame"),
        ({"positions": [(0.4, np.nan, 0.2)]}, "finite"),
    ],
)
def test_ik_on_branch_refuses_bad_input(tooled: UR5eModel, kwargs: dict[str, object], match: str) -> None:
    args: dict[str, object] = {
        "rotation": np.eye(3),
        "positions": [(0.4, 0.0, 0.2)],
        "branch": "shoulder_left/elbow_up/wrist_b",
    }
    args.update(kwargs)
    with pytest.raises(ModelError, match=match):
        tooled.ik_on_branch(**args)  # type: ignore[arg-type]


def test_vectorised_seeds_equal_the_one_pose_solver(tooled: UR5eModel) -> None:
    from ur5e_impulse_twin.core.ik import ur_analytic_ik, ur_branch_ik

    rng = np.random.default_rng(25)
    dh = tooled.description["dh"]
    poses = [tooled.dh_tool0(q).homogeneous for q in random_q(rng, 40)]
    poses.append(np.diag([1.0, 1.0, 1.0, 1.0]))  # the base: out of reach of every branch
    poses[-1][:3, 3] = (0.0, 0.0, 3.0)
    t06 = np.array([np.diag([-1.0, -1.0, 1.0, 1.0]) @ p for p in poses])  # base_link -> DH base
    one = [dict(ur_analytic_ik(t, dh["d"], dh["a"])) for t in t06]
    for branch in {b for sol in one for b in sol}:
        seeds, ok = ur_branch_ik(t06, dh["d"], dh["a"], branch)
        for k, sol in enumerate(one):
            assert ok[k] == (branch in sol)
            if ok[k]:
                assert np.allclose(seeds[k], sol[branch], atol=1e-12)
            else:
                assert np.isnan(seeds[k]).all()
