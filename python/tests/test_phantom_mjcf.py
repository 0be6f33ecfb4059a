"""robots/phantom-1.5a.xml, the built-in PHANToM Premium 1.5A as a MuJoCo closed chain, against
the built-in closed form (docs/MODEL.md sections 1.1-1.4) that the package exposes as
`Scenario.robot`, and served by scripts/mujoco_plant.py as j1, j2, j3.

The tolerances are about 3 times the largest error measured with MuJoCo 4.2.0 on the same
samples (the numbers measured are given at each; where the error is rounding, a fixed bound).
What is left comes from MuJoCo's soft constraints: the parallelogram's equalities at solimp 0.9999 (MuJoCo's maximum) and the
friction and limit rows at solimp 1e-4 (its minimum), see the file's header comment.
"""

from __future__ import annotations

import importlib.util
import math

import numpy as np
import pytest

import teleop
from conftest import CONFIGS, REPO

mujoco = pytest.importorskip(
    "mujoco",
    reason="the MuJoCo model of the PHANToM needs the mujoco package (pip install mujoco)",
    exc_type=ImportError,
)

MJCF = REPO / "robots" / "phantom-1.5a.xml"
PLANT = REPO / "scripts" / "mujoco_plant.py"
SERVED = ["j1", "j2", "j3"]
PASSIVE = ["elbow", "crank"]


@pytest.fixture(scope="module")
def robot():
    return teleop.load_scenario(CONFIGS / "comparison-nopayload.toml").robot


@pytest.fixture(scope="module")
def plant_module():
    spec = importlib.util.spec_from_file_location("mujoco_plant", PLANT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


class Arm:
    """The MJCF's model and data, with the closed chain's state set from (q, qd) of j1..j3."""

    def __init__(self, rigid_only=True):
        self.m = mujoco.MjModel.from_xml_path(str(MJCF))
        self.d = mujoco.MjData(self.m)
        joint = lambda n: self.m.joint(n)  # noqa: E731
        self.qadr = [int(joint(n).qposadr[0]) for n in SERVED]
        self.dadr = [int(joint(n).dofadr[0]) for n in SERVED]
        self.elbow = (int(joint("elbow").qposadr[0]), int(joint("elbow").dofadr[0]))
        self.crank = (int(joint("crank").qposadr[0]), int(joint("crank").dofadr[0]))
        if rigid_only:  # the rigid body alone: no friction (the joints' and the tendons'), no stops
            self.m.dof_damping[:] = 0.0
            self.m.dof_frictionloss[:] = 0.0
            self.m.tendon_frictionloss[:] = 0.0
            self.m.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_LIMIT)

    def set(self, q, qd):
        d = self.d
        d.qpos[:] = 0.0
        d.qvel[:] = 0.0
        d.qpos[self.qadr] = q
        d.qvel[self.dadr] = qd
        # the passive joints where the parallelogram puts them: elbow = q3 - q2, crank = q2 - q3
        d.qpos[self.elbow[0]], d.qvel[self.elbow[1]] = q[2] - q[1], qd[2] - qd[1]
        d.qpos[self.crank[0]], d.qvel[self.crank[1]] = q[1] - q[2], qd[1] - qd[2]

    def qdd(self, q, qd, tau):
        self.set(q, qd)
        self.d.qfrc_applied[:] = 0.0
        self.d.qfrc_applied[self.dadr] = tau
        mujoco.mj_forward(self.m, self.d)
        return self.d.qacc[self.dadr].copy()

    def hold_torque(self, q):
        """The torque that keeps the arm at rest at q (qdd = 0): MuJoCo's gravity torque."""
        zero = np.zeros(3)
        a0 = self.qdd(q, zero, zero)
        minv = np.column_stack([self.qdd(q, zero, e) - a0 for e in np.eye(3)])
        return -np.linalg.solve(minv, a0)

    def row_forces(self, kind):
        """The generalized force of the constraint rows of one kind on j1..j3."""
        d = self.d
        rows = np.flatnonzero(d.efc_type[: d.nefc] == int(kind))
        jac = np.array(d.efc_J[: d.nefc * self.m.nv]).reshape(d.nefc, self.m.nv)
        return (jac[rows].T @ d.efc_force[: d.nefc][rows])[self.dadr]


def closed_form_qdd(robot, q, qd, tau):
    return np.linalg.solve(robot.mass_matrix(q), tau - robot.coriolis(q, qd) - robot.gravity(q))


def inside_range(robot, rng, n, margin=0.02):
    lim = np.asarray(robot.joint_limits)
    return rng.uniform(lim[:, 0] + margin, lim[:, 1] - margin, size=(n, 3))


def test_the_plant_serves_j1_j2_j3_and_closes_the_chain(plant_module):
    p = plant_module.MujocoPlant(str(MJCF), 2_000_000, 4, q0=[0.1, 0.1, -0.1], log=lambda s: None)
    assert p.names == SERVED
    assert "motors" in p.served_from
    assert p.model.nu == 3 and p.model.neq == 2
    # --q0 moved the passive joints onto the constraint: elbow = q3 - q2, crank = q2 - q3
    assert p.eq_residual < 1e-12
    elbow, crank = (int(p.model.joint(n).qposadr[0]) for n in PASSIVE)
    assert p.data.qpos[elbow] == pytest.approx(-0.2, abs=1e-12)
    assert p.data.qpos[crank] == pytest.approx(0.2, abs=1e-12)
    assert p.model.opt.timestep == pytest.approx(0.5e-3)
    assert mujoco.mjtIntegrator(p.model.opt.integrator).name == "mjINT_RK4"
    q, qd, effort = p.state()
    assert q == pytest.approx([0.1, 0.1, -0.1]) and qd == [0.0] * 3 and effort == [0.0] * 3
    for _ in range(10):
        q, qd, effort = p.step([0.01, -0.02, 0.03])
    assert all(math.isfinite(x) for x in q + qd) and effort == [0.01, -0.02, 0.03]


def test_the_plant_serves_every_joint_of_a_model_without_motors(plant_module):
    # A URDF has no actuators: every hinge and slide joint, as before.
    p = plant_module.MujocoPlant(str(REPO / "robots" / "planar-2link.urdf"), 2_000_000, 4,
                                 fix_inertia=True, log=lambda s: None)
    assert p.names == ["planar_joint1", "planar_joint2"]
    # --serve picks and orders joints explicitly
    p = plant_module.MujocoPlant(str(MJCF), 2_000_000, 4, log=lambda s: None,
                                 serve=["j3", "j1", "j2"])
    assert p.names == ["j3", "j1", "j2"]


def test_tip_is_the_built_in_forward_kinematics(robot):
    arm = Arm()
    rng = np.random.default_rng(11)
    worst = 0.0
    for q in inside_range(robot, rng, 50):
        arm.set(q, np.zeros(3))
        mujoco.mj_kinematics(arm.m, arm.d)
        worst = max(worst, np.max(np.abs(arm.d.site("tip").xpos - robot.forward_kinematics(q))))
    assert worst < 1e-12, worst  # measured 1.1e-16 m


def test_acceleration_matches_the_closed_form(robot):
    """MuJoCo's qacc of j1..j3 against M^-1 (tau - C qd - g) at 200 random states within the
    joint range, |qd| <= 3 rad/s, |tau| <= 0.2 Nm (the scenario's tau_max)."""
    arm = Arm()
    rng = np.random.default_rng(1)
    qs = inside_range(robot, rng, 200)
    worst_rel, worst_abs = 0.0, 0.0
    for q in qs:
        qd = rng.uniform(-3.0, 3.0, 3)
        tau = rng.uniform(-0.2, 0.2, 3)
        got, want = arm.qdd(q, qd, tau), closed_form_qdd(robot, q, qd, tau)
        err = np.max(np.abs(got - want))
        worst_abs = max(worst_abs, err)
        worst_rel = max(worst_rel, err / max(np.max(np.abs(want)), 1.0))
    # measured: 1.21e-4 relative (to the largest |qdd| of the state, at least 1 rad/s^2),
    # 9.5e-3 rad/s^2
    assert worst_rel < 4e-4, worst_rel
    assert worst_abs < 3e-2, worst_abs


def test_gravity_torque_at_rest_matches(robot):
    arm = Arm()
    rng = np.random.default_rng(2)
    worst = 0.0
    for q in inside_range(robot, rng, 40):
        worst = max(worst, np.max(np.abs(arm.hold_torque(q) - robot.gravity(q))))
    # |g| is up to 0.074 Nm; measured 7.0e-6 Nm
    assert worst < 2.5e-5, worst
    # and at q = 0 exactly: g = (0, kg2, 0) with kg2 = -0.016298 Nm (MODEL.md 1.2)
    g0 = arm.hold_torque(np.zeros(3))
    assert g0 == pytest.approx(robot.gravity(np.zeros(3)), abs=1e-5)  # measured 3.1e-6 Nm
    assert g0[1] == pytest.approx(-0.016298, abs=2e-5)


def test_free_motion_follows_an_rk4_of_the_closed_form(robot):
    """0.5 s from the slave's initial state, gravity and sinusoidal torques, viscous friction in
    both, at 0.5 ms: MuJoCo's RK4 against a classical RK4 of the closed form."""
    arm = Arm()
    arm.m.dof_damping[arm.dadr] = 5e-4
    h, steps = 0.5e-3, 1000
    q0 = np.array([0.1, 0.1, -0.1])
    arm.set(q0, np.zeros(3))

    def tau(t):
        return np.array([0.05 * math.sin(2 * math.pi * t), 0.05 * math.sin(1.4 * math.pi * t),
                         0.03 * math.sin(2.6 * math.pi * t)])

    def f(x, u):
        q, qd = x[:3], x[3:]
        return np.concatenate([qd, closed_form_qdd(robot, q, qd, u - 5e-4 * qd)])

    x = np.concatenate([q0, np.zeros(3)])
    worst = 0.0
    for k in range(steps):
        u = tau(k * h)
        k1 = f(x, u)
        k2 = f(x + h / 2 * k1, u)
        k3 = f(x + h / 2 * k2, u)
        k4 = f(x + h * k3, u)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        arm.d.qfrc_applied[:] = 0.0
        arm.d.qfrc_applied[arm.dadr] = u
        mujoco.mj_step(arm.m, arm.d)
        worst = max(worst, np.max(np.abs(arm.d.qpos[arm.qadr] - x[:3])))
    assert np.max(np.abs(x[:3] - q0)) > 0.1  # it did move
    # measured 1.6e-8 rad (2 s of the same: 1.6e-7 rad)
    assert worst < 5e-8, worst


FRICTION_BOUND_NM = np.array([0.002635, 0.004466, 0.002899])
FRICTION_SLOPE_NMS = np.array([0.04397, 0.03619, 0.01224])


def friction_pieces(qd):
    """The file's friction law: three saturated dampers per joint (its header comment)."""
    qd = np.asarray(qd, dtype=float)[:, None]
    pieces = np.clip(FRICTION_SLOPE_NMS * qd / FRICTION_BOUND_NM, -1, 1)
    return -np.sum(FRICTION_BOUND_NM * pieces, axis=1)


def test_the_friction_pieces_fit_the_built_in_tanh():
    qd = np.linspace(-2.0, 2.0, 400_001)
    err = np.max(np.abs(friction_pieces(qd) + 0.01 * np.tanh(10 * qd)))
    assert err < 1.75e-4, err  # 1.739e-4 Nm, the fit's largest error
    assert FRICTION_BOUND_NM.sum() == pytest.approx(0.01, abs=1e-12)


def test_friction_and_stops_give_the_built_in_laws(robot):
    """Friction (the joint's row and its two tendons' rows): the three pieces, close to the
    built-in -0.01 tanh(10 qd). Stops: -10 (q - limit) - 0.05 qd beyond a limit, pushing out
    only (the built-in: -10 (q - limit) - 0.1 qd while moving further in).

    Each row also takes eps qdd, eps = d / ((1 - d) w0) with d = 1e-4 and w0 the joint's
    dof_invweight0, like a small inertia while it is not at its bound (the file's header
    comment): the row law below includes it, the comparison with tanh does not."""
    arm = Arm(rigid_only=False)
    lim = np.asarray(robot.joint_limits)
    eps = 1e-4 / ((1 - 1e-4) * arm.m.dof_invweight0[arm.dadr])
    rng = np.random.default_rng(3)
    worst_rows, worst_tanh, worst_stop = 0.0, 0.0, 0.0
    for _ in range(100):  # within the range: friction alone
        q = rng.uniform(lim[:, 0] + 0.02, lim[:, 1] - 0.02)
        qd = rng.uniform(-1.0, 1.0, 3) * rng.choice([1.0, 0.1], 3)
        qdd = arm.qdd(q, qd, rng.uniform(-0.2, 0.2, 3))
        friction = (arm.row_forces(mujoco.mjtConstraint.mjCNSTR_FRICTION_DOF)
                    + arm.row_forces(mujoco.mjtConstraint.mjCNSTR_FRICTION_TENDON))
        rows = np.sum(np.clip(-FRICTION_SLOPE_NMS * qd[:, None] - (eps * qdd)[:, None],
                              -FRICTION_BOUND_NM, FRICTION_BOUND_NM), axis=1)
        worst_rows = max(worst_rows, np.max(np.abs(friction - rows)))
        worst_tanh = max(worst_tanh, np.max(np.abs(friction + 0.01 * np.tanh(10 * qd))))
    for _ in range(100):  # up to 0.05 rad beyond the range
        q = rng.uniform(lim[:, 0] - 0.05, lim[:, 1] + 0.05)
        qd = rng.uniform(-1.0, 1.0, 3)
        qdd = arm.qdd(q, qd, rng.uniform(-0.2, 0.2, 3))
        stop = arm.row_forces(mujoco.mjtConstraint.mjCNSTR_LIMIT_JOINT)
        above, below = q > lim[:, 1], q < lim[:, 0]
        push = lambda limit: -10 * (q - limit) - 0.05 * qd - eps * qdd  # noqa: E731
        want = (np.where(above, np.minimum(0.0, push(lim[:, 1])), 0.0)
                + np.where(below, np.maximum(0.0, push(lim[:, 0])), 0.0))
        worst_stop = max(worst_stop, np.max(np.abs(stop - want)))
    # measured 1.3e-8 Nm (the rows), 2.3e-4 Nm (against tanh: the fit's 1.74e-4 and eps qdd),
    # 1.0e-6 Nm (the stops: k, b rounded to 6 digits in the file)
    assert worst_rows < 5e-8, worst_rows
    assert worst_tanh < 7e-4, worst_tanh
    assert worst_stop < 3e-6, worst_stop
    # the viscous part is the joints' damping, the built-in 5e-4 Nms/rad exactly
    assert list(arm.m.dof_damping[arm.dadr]) == [5e-4] * 3
    assert np.array_equal(np.array([arm.m.jnt_range[arm.m.joint(n).id] for n in SERVED]), lim)
