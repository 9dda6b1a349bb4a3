"""Issue 3: the GPI observer on the two-link model and on MuJoCo in contact."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from helpers import simulate, surface_point, two_link_ik

from mjforce.engine.readout import read_contact
from mjforce.estimators.gpi import GPIConfig, GPIObserver, clutch, hurwitz_gains
from mjforce.plugins.estimator import EstimatorContext, Measurement
from mjforce.world.model import PAPER_MODEL, Robot, load_mjcf


def test_default_gains_are_the_binomial_of_s_plus_lambda() -> None:
    # (s + 20)^4 = s^4 + 80 s^3 + 2400 s^2 + 32000 s + 160000
    assert np.array_equal(hurwitz_gains(2, 20.0), [80.0, 2400.0, 32000.0, 160000.0])


def _no_coulomb() -> Robot:
    def edit(spec: mujoco.MjSpec) -> None:
        for j in spec.joints:
            j.frictionloss = 0.0

    return load_mjcf(PAPER_MODEL, edit=edit)


@pytest.mark.parametrize("p", [1, 2, 3])
def test_free_motion_with_unknown_constant_torque(p: int) -> None:
    """The arm moves in free space under PD control while an unknown constant torque acts;
    velocity converges and H z^_1 recovers the torque (Coulomb friction is removed so that
    the torque is the only unmodelled term)."""
    robot = _no_coulomb()
    dyn = robot.dynamics
    tau_ext = np.array([1.5, -0.7])
    qc = np.array([2.0, 0.5])

    def pd(t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        qd, vd = qc + 0.3 * np.sin(2 * t), 0.6 * np.cos(2 * t) * np.ones(2)
        return dyn.gravity(q) - 50 * (q - qd) - 5 * (v - vd)

    def push(d: mujoco.MjData) -> None:
        d.qfrc_applied[:] = tau_ext

    obs = GPIObserver(GPIConfig(p=p), EstimatorContext(dyn, 1e-3))
    v_err, tau_err = 0.0, 0.0
    for t, q, tau, d in simulate(robot, qc, pd, 3.0, extra=push):
        e = obs.update(Measurement(t, q, tau))
        if t >= 2.0:
            v_err = max(v_err, np.abs(e.qdot - d.qvel).max())
            implied = dyn.mass_matrix(q) @ e.disturbance[0]
            tau_err = max(tau_err, np.abs(implied - tau_ext).max())
    # p = 1 models the disturbance as constant, but z_1 = H^-1 tau_ext varies with the posture
    bound = {1: (0.1, 0.06), 2: (0.02, 0.02), 3: (0.003, 0.006)}[p]
    assert v_err < bound[0] and tau_err < bound[1], (v_err, tau_err)


def _press(paper: Robot, angle: float, force: float, n0: np.ndarray, seconds: float):
    dyn, surf = paper.dynamics, paper.surface
    q0 = two_link_ik(surface_point(surf.centre, surf.radius, angle))

    def press(t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        return dyn.gravity(q) - surf.constraint_jacobian(dyn.tip_position(q), dyn.tip_jacobian(q)) * force

    obs = GPIObserver(GPIConfig(initial_normal=tuple(n0)), EstimatorContext(dyn, 1e-3))
    for t, q, tau, d in simulate(paper, q0, press, seconds):
        yield t, obs.update(Measurement(t, q, tau)), d


@pytest.mark.parametrize("angle", [70.0, 100.0, 135.0])
def test_force_and_normal_estimates_in_a_press(paper: Robot, angle: float) -> None:
    """Tip pressed at 30 N: eq. (19) matches MuJoCo's contact force within 5% at steady state,
    and eq. (20) converges to the true normal from a 20 degree error. At rest in a normal press
    the joints' Coulomb friction carries (almost) no torque, so it does not enter the error."""
    th = np.radians(angle + 20.0)
    n0 = np.array([np.cos(th), np.sin(th)])
    true_n = np.array([np.cos(np.radians(angle)), np.sin(np.radians(angle))])
    steps = list(_press(paper, angle, 30.0, n0, 2.0))
    assert np.degrees(np.arccos(steps[0][1].normal @ true_n)) == pytest.approx(20.0)
    _, e, d = steps[-1]
    c = read_contact(paper.mj, d, paper.surface_geom, paper.tip_geom)
    assert e.force_N == pytest.approx(c.normal_force_N, rel=0.05)
    assert np.degrees(np.arccos(min(1.0, e.normal @ true_n))) < 1.0
    friction = d.efc_force[d.efc_type == mujoco.mjtConstraint.mjCNSTR_FRICTION_DOF]
    assert np.abs(friction).max() < 1e-3


def test_clutch_zero_at_start_and_untouched_after() -> None:
    assert clutch(0.0, 0.1) == 0.0 and clutch(0.1, 0.1) == 1.0 and clutch(0.5, 0.1) == 1.0
    assert clutch(0.05, 0.1) == pytest.approx(np.sin(np.pi / 4) ** 8)
    robot = _no_coulomb()
    dyn = robot.dynamics
    qc = np.array([1.0, 0.8])

    def pd(t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        return dyn.gravity(q) - 30 * (q - qc - 0.2 * np.sin(3 * t))

    ctx = EstimatorContext(dyn, 1e-3)
    clutched, plain = (
        GPIObserver(GPIConfig(clutch_time_s=0.2), ctx),
        GPIObserver(GPIConfig(clutch_time_s=0.0), ctx),
    )
    for t, q, tau, _ in simulate(robot, qc, pd, 0.5):
        a, b = clutched.update(Measurement(t, q, tau)), plain.update(Measurement(t, q, tau))
        if t == 0.0:
            assert np.all(a.qdot == 0) and np.all(a.disturbance == 0)
        if t >= 0.2:
            assert np.array_equal(a.qdot, b.qdot)
            assert np.array_equal(a.disturbance, b.disturbance)
        elif t > 0.0:
            s = clutch(t, 0.2)
            assert np.allclose(a.qdot, s * b.qdot, rtol=1e-12, atol=0)
