"""Issue 2: the model layer, Pinocchio against MuJoCo and against the textbook."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import mujoco
import numpy as np
import pytest

from mjforce.world.model import PAPER_MODEL, Robot, load_robot
from mjforce.world.validate import TOLERANCE, compare, relative_error

STATES = 100


def test_pinocchio_matches_mujoco_on_random_states(any_robot: Robot) -> None:
    a = compare(any_robot, states=STATES, seed=1)
    assert a.states >= 100
    assert a.H <= TOLERANCE, a
    assert a.bias <= TOLERANCE, a
    assert a.gravity <= TOLERANCE, a
    assert a.jacobian <= TOLERANCE, a


def test_tip_position_and_jdot_match_mujoco(any_robot: Robot) -> None:
    m, dyn = any_robot.mj, any_robot.dynamics
    d = mujoco.MjData(m)
    rng = np.random.default_rng(2)
    jac0, jac1 = np.zeros((3, m.nv)), np.zeros((3, m.nv))
    h = 1e-6
    for _ in range(20):
        q = rng.uniform(-np.pi, np.pi, m.nq)
        v = rng.uniform(-2, 2, m.nv)
        d.qpos[:] = q
        mujoco.mj_forward(m, d)
        assert np.allclose(dyn.tip_position(q), d.site_xpos[any_robot.tip_site], atol=1e-12)
        # Jdot qdot by central difference of MuJoCo's Jacobian along qdot
        d.qpos[:] = q + h * v
        mujoco.mj_forward(m, d)
        mujoco.mj_jacSite(m, d, jac1, None, any_robot.tip_site)
        d.qpos[:] = q - h * v
        mujoco.mj_forward(m, d)
        mujoco.mj_jacSite(m, d, jac0, None, any_robot.tip_site)
        fd = (jac1 - jac0) / (2 * h) @ v
        assert relative_error(dyn.tip_jdot_qdot(q, v), fd) < 1e-6


def _paper_parameters() -> dict[str, float]:
    """Masses, lengths, centres of mass and inertias, read from the XML text itself."""
    root = ET.parse(PAPER_MODEL).getroot()
    b1 = root.find(".//body[@name='link1']")
    b2 = root.find(".//body[@name='link2']")
    site = root.find(".//site[@name='tip']")
    in1, in2 = b1.find("inertial"), b2.find("inertial")
    return dict(
        m1=float(in1.get("mass")),
        m2=float(in2.get("mass")),
        l1=float(b2.get("pos").split()[0]),
        l2=float(site.get("pos").split()[0]),
        lc1=float(in1.get("pos").split()[0]),
        lc2=float(in2.get("pos").split()[0]),
        I1=float(in1.get("diaginertia").split()[2]),
        I2=float(in2.get("diaginertia").split()[2]),
        g=-float(root.find("option").get("gravity").split()[1]),
    )


def _textbook(p: dict[str, float], q: np.ndarray, v: np.ndarray):
    """The planar two-link arm with gravity along -y (e.g. Spong, Robot Modeling and Control)."""
    m1, m2, l1, lc1, lc2, I1, I2, g = (p[k] for k in ("m1", "m2", "l1", "lc1", "lc2", "I1", "I2", "g"))
    c1, c2, c12, s2 = np.cos(q[0]), np.cos(q[1]), np.cos(q[0] + q[1]), np.sin(q[1])
    H = np.array(
        [
            [
                m1 * lc1**2 + I1 + m2 * (l1**2 + lc2**2 + 2 * l1 * lc2 * c2) + I2,
                m2 * (lc2**2 + l1 * lc2 * c2) + I2,
            ],
            [m2 * (lc2**2 + l1 * lc2 * c2) + I2, m2 * lc2**2 + I2],
        ]
    )
    h = -m2 * l1 * lc2 * s2
    C = np.array([[h * v[1], h * (v[0] + v[1])], [-h * v[0], 0.0]])
    grav = np.array([(m1 * lc1 + m2 * l1) * g * c1 + m2 * lc2 * g * c12, m2 * lc2 * g * c12])
    return H, C, grav


def test_closed_form_two_link_agrees(paper: Robot) -> None:
    p = _paper_parameters()
    assert p["m1"] == 3.9473 and p["m2"] == 0.6232 and p["l1"] == 0.38 and p["l2"] == 0.38
    m, dyn = paper.mj, paper.dynamics
    d = mujoco.MjData(m)
    M = np.zeros((2, 2))
    rng = np.random.default_rng(3)
    for _ in range(100):
        q, v = rng.uniform(-np.pi, np.pi, 2), rng.uniform(-3, 3, 2)
        H, C, g = _textbook(p, q, v)
        assert relative_error(dyn.mass_matrix(q), H) < 1e-9
        assert relative_error(dyn.coriolis_matrix(q, v), C) < 1e-9
        assert relative_error(dyn.gravity(q), g) < 1e-9
        d.qpos[:], d.qvel[:] = q, v
        mujoco.mj_forward(m, d)
        mujoco.mj_fullM(m, d, M)
        assert relative_error(M, H) < 1e-9
        assert relative_error(d.qfrc_bias, C @ v + g) < 1e-9
        l1, l2 = p["l1"], p["l2"]
        tip = [l1 * np.cos(q[0]) + l2 * np.cos(q.sum()), l1 * np.sin(q[0]) + l2 * np.sin(q.sum())]
        assert np.allclose(dyn.tip_position(q)[:2], tip, atol=1e-12)


@pytest.mark.parametrize("name", ["paper", "ur5"])
def test_properties_2_1_to_2_3(name: str) -> None:
    dyn = load_robot(name).dynamics
    rng = np.random.default_rng(4)
    h = 1e-6
    for _ in range(100):
        q, v = rng.uniform(-np.pi, np.pi, dyn.n), rng.uniform(-3, 3, dyn.n)
        H = dyn.mass_matrix(q)
        # 2.1: symmetric positive definite
        assert np.array_equal(H, H.T)
        assert np.linalg.eigvalsh(H).min() > 0
        # 2.2: Hdot - 2C skew, Hdot by central difference along q(t) = q + v t
        Hdot = (dyn.mass_matrix(q + h * v) - dyn.mass_matrix(q - h * v)) / (2 * h)
        S = Hdot - 2 * dyn.coriolis_matrix(q, v)
        assert np.abs(S + S.T).max() < 1e-7 * max(1.0, np.abs(S).max())
        # 2.3: C(q, x) y = C(q, y) x
        x, y = rng.normal(size=dyn.n), rng.normal(size=dyn.n)
        lhs, rhs = dyn.coriolis_matrix(q, x) @ y, dyn.coriolis_matrix(q, y) @ x
        assert relative_error(lhs, rhs) < 1e-10


def test_acceleration_is_the_inverse_dynamics_without_friction(any_robot: Robot) -> None:
    from mjforce.compiled.linalg import solve

    dyn = any_robot.dynamics
    rng = np.random.default_rng(9)
    for _ in range(50):
        q, v, tau = (rng.uniform(-2, 2, dyn.n) for _ in range(3))
        expected = np.linalg.solve(dyn.mass_matrix(q), tau - dyn.bias(q, v))
        assert relative_error(dyn.acceleration(q, v, tau), expected) < 1e-9
        H = dyn.mass_matrix(q)
        assert relative_error(solve(H, tau), np.linalg.solve(H, tau)) < 1e-12


def test_scenario_joint_friction_reaches_both_engines() -> None:
    """model.joint_damping / joint_coulomb edit the MJCF before it is compiled (MuJoCo 4 keeps
    damping as a 3-vector whose first entry is the viscous coefficient)."""
    from mjforce.scenario.build import build
    from mjforce.scenario.scenario import load

    sim = build(load("paper-levant", ["model.joint_damping=[0.7, 0.3]", "model.joint_coulomb=[0.05, 0.06]"]))
    np.testing.assert_array_equal(sim.robot.mj.dof_damping, [0.7, 0.3])
    np.testing.assert_array_equal(sim.robot.mj.dof_frictionloss, [0.05, 0.06])
    np.testing.assert_array_equal(np.diag(sim.robot.dynamics.D), [0.7, 0.3])
    np.testing.assert_array_equal(sim.robot.dynamics.coulomb, [0.05, 0.06])
