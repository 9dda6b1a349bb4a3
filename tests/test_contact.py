"""Issue 2: MuJoCo's stiff contact and joint friction against the rigid model (1)."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from helpers import multiplier_matches_mujoco, press, surface_point, two_link_ik

from mjforce.engine.readout import read_contact
from mjforce.world.model import PAPER_MODEL, Robot, load_mjcf
from mjforce.world.rigid import contact_multiplier


@pytest.mark.parametrize("angle", [60.0, 90.0, 130.0])
@pytest.mark.parametrize("force", [5.0, 20.0, 60.0])
def test_press_force_and_penetration(paper: Robot, angle: float, force: float) -> None:
    q0 = two_link_ik(surface_point(paper.surface.centre, paper.surface.radius, angle))
    *_, d = press(paper, q0, lambda t: force, seconds=0.5)
    c = read_contact(paper.mj, d, paper.surface_geom, paper.tip_geom)
    assert c.active
    assert c.normal_force_N == pytest.approx(force, rel=0.01)
    assert 0.0 <= c.penetration_m <= 0.2e-3
    # the contact normal is the circle's outward normal at the tip
    x = paper.dynamics.tip_position(d.qpos)[:2]
    assert np.allclose(c.normal[:2], paper.surface.normal(x), atol=1e-6)
    assert np.abs(d.qvel).max() < 1e-6  # it settled, no instability


def test_tip_point_touches_the_circle_exactly(paper: Robot) -> None:
    """The tip sphere's radius is taken off the surface geom: zero distance at first touch, to
    rounding (the sign of a 1e-17 distance, and with it whether MuJoCo lists a contact there,
    differs between CPUs: measured 2.8e-17, no contact, on an AMD EPYC); a micrometre in, one
    contact of that depth; a micrometre out, none."""
    m = paper.mj
    d = mujoco.MjData(m)
    assert paper.surface.centre == (0.4, 0.0) and paper.surface.radius == pytest.approx(0.1)
    for radius, contacts in ((0.1, None), (0.1 - 1e-6, 1), (0.1 + 1e-6, 0)):
        d.qpos[:] = two_link_ik(surface_point((0.4, 0.0), radius, 90.0))
        mujoco.mj_forward(m, d)
        dist = mujoco.mj_geomDistance(m, d, paper.surface_geom, paper.tip_geom, 1.0, None)
        assert abs(dist - (radius - 0.1)) < 1e-12, (radius, dist)
        if contacts is not None:
            assert d.ncon == contacts and (contacts == 0 or abs(d.contact.dist[0] - (radius - 0.1)) < 1e-12)


def test_rigid_multiplier_in_a_quasi_staticpress(paper: Robot) -> None:
    """Ramp the press 5 -> 60 N over 2 s; MuJoCo's force follows the multiplier of eq. (1)."""
    q0 = two_link_ik(surface_point(paper.surface.centre, paper.surface.radius, 110.0))
    ramp = lambda t: 5.0 + 55.0 * min(t / 2.0, 1.0)  # noqa: E731
    checked = 0
    for d in press(paper, q0, ramp, seconds=2.0, every=1000):
        if d.time < 0.1:
            continue
        c = read_contact(paper.mj, d, paper.surface_geom, paper.tip_geom)
        lam = contact_multiplier(paper.dynamics, paper.surface, d.qpos, d.qvel, d.ctrl)
        assert c.normal_force_N == pytest.approx(lam, rel=0.02)
        checked += 1
    assert checked >= 15


def test_rigid_multiplier_under_random_torques() -> None:
    """At a pressed rest state, add random torques: the instantaneous contact force is the
    rigid multiplier. Joint Coulomb friction is removed here: at rest it is set-valued, so
    eq. (1) alone does not say what it is."""

    def no_coulomb(spec: mujoco.MjSpec) -> None:
        for j in spec.joints:
            j.frictionloss = 0.0

    robot = load_mjcf(PAPER_MODEL, edit=no_coulomb)
    q0 = two_link_ik(surface_point(robot.surface.centre, robot.surface.radius, 80.0))
    *_, d = press(robot, q0, lambda t: 30.0, seconds=0.3)
    assert multiplier_matches_mujoco(robot, d, tries=50, seed=5) >= 20


def _free_state(robot: Robot) -> mujoco.MjData:
    """The arm away from the surface (tip up and left), at rest."""
    d = mujoco.MjData(robot.mj)
    d.qpos[:] = [2.0, 0.5]
    mujoco.mj_forward(robot.mj, d)
    assert d.ncon == 0
    return d


@pytest.mark.parametrize("joint", [0, 1])
def test_joint_stays_still_below_coulomb_level(paper: Robot, joint: int) -> None:
    m, dyn = paper.mj, paper.dynamics
    d = _free_state(paper)
    q0 = d.qpos.copy()
    extra = np.zeros(2)
    extra[joint] = 0.8 * dyn.coulomb[joint]
    for _ in range(10000):  # 1 s
        d.ctrl[:] = dyn.gravity(d.qpos) + extra
        mujoco.mj_step(m, d)
    assert np.abs(d.qpos - q0).max() < 1e-4
    # and slides above it
    extra[joint] = 1.5 * dyn.coulomb[joint]
    for _ in range(10000):
        d.ctrl[:] = dyn.gravity(d.qpos) + extra
        mujoco.mj_step(m, d)
    assert abs(d.qpos[joint] - q0[joint]) > 1e-2


def test_sliding_friction_is_coulomb_plus_viscous(paper: Robot) -> None:
    """While both joints slide, MuJoCo's acceleration is eq. (1) with
    tau_F = Fc sign(qdot) + D qdot, and its damping force is D qdot."""
    m, dyn = paper.mj, paper.dynamics
    d = _free_state(paper)
    rng = np.random.default_rng(6)
    for _ in range(50):
        v = rng.uniform(0.2, 2.0, 2) * rng.choice([-1.0, 1.0], 2)
        tau = rng.uniform(-5, 5, 2)
        d.qvel[:], d.ctrl[:] = v, tau
        mujoco.mj_forward(m, d)
        assert np.allclose(-d.qfrc_damper, dyn.D @ v, rtol=1e-12, atol=0)
        H = dyn.mass_matrix(d.qpos)
        qdd = np.linalg.solve(H, tau - dyn.bias(d.qpos, v) - dyn.friction(v))
        assert np.allclose(d.qacc, qdd, rtol=1e-6, atol=1e-6)
    assert np.all(dyn.coulomb > 0) and np.all(np.diag(dyn.D) > 0)


def _in_and_out(robot: Robot, steps: int = 3000, sideways: np.ndarray | None = None):
    """The tip pressed on the surface at 90 degrees, pulled away and back every 500 steps (in and
    out of contact); yields MuJoCo's data after each step, forward-computed."""
    m, dyn = robot.mj, robot.dynamics
    d = mujoco.MjData(m)
    q0 = two_link_ik(surface_point(robot.surface.centre, robot.surface.radius, 90.0))
    d.qpos[:] = q0
    Jphi = robot.surface.constraint_jacobian(dyn.tip_position(q0), dyn.tip_jacobian(q0))
    extra = np.zeros(m.nu) if sideways is None else sideways
    for k in range(steps):
        push = 20.0 if (k // 500) % 2 == 0 else -5.0
        d.ctrl[:] = dyn.gravity(d.qpos) - Jphi * push - 2.0 * d.qvel + extra
        mujoco.mj_step(m, d)
        mujoco.mj_forward(m, d)
        yield d


def test_the_only_pair_shortcut_reads_the_same_contact(paper) -> None:
    """The paper's model can only make tip-surface contacts, so the loop skips the search."""

    from mjforce.engine.readout import contact_force, only_pair_collides

    m, g = paper.mj, (paper.surface_geom, paper.tip_geom)
    assert only_pair_collides(m, *g)
    assert not only_pair_collides(m, g[0], g[0])
    seen = 0
    for d in _in_and_out(paper):
        assert contact_force(m, d, *g, only_pair=True) == contact_force(m, d, *g)
        seen += d.ncon > 0
    assert 0 < seen < 3000


@pytest.mark.parametrize("friction", [0.0, 0.3])
def test_the_contact_sensor_reads_what_the_contact_list_does(friction: float) -> None:
    """The loop reads MuJoCo's contact sensor (a fixed slice of sensordata) where it sees every
    contact: found, the normal force and the distance, bit for bit those of the contact list,
    in and out of contact, frictionless (condim 1) and with friction (condim 3)."""
    from mjforce.engine.readout import contact_force, sensor_reads_pair

    def edit(spec: mujoco.MjSpec) -> None:
        for pair in spec.pairs:
            pair.friction = [friction, friction, *pair.friction[2:]]
            pair.condim = 3 if friction > 0 else 1

    robot = load_mjcf(PAPER_MODEL, edit=edit)
    m, g, adr = robot.mj, (robot.surface_geom, robot.tip_geom), robot.contact_sensor
    assert adr >= 0 and sensor_reads_pair(m, adr, *g)
    assert not sensor_reads_pair(m, -1, *g)
    seen = 0
    for d in _in_and_out(robot, sideways=np.array([0.5, -0.3])):  # sliding too, for the friction
        active, force, depth = contact_force(m, d, *g)
        s = d.sensordata[adr : adr + 5]
        assert (s[0] > 0) == active
        if active:
            assert (s[1], -s[4]) == (force, depth)
            seen += 1
    assert 0 < seen < 3000
