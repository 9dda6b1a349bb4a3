"""Issue 14: 3-D surfaces, the UR5 composed with a tool and a surface, its contact physics,
the general inverse kinematics, and the UR5 built-ins."""

from __future__ import annotations

from functools import cache

import mujoco
import numpy as np
import pytest
from helpers import multiplier_matches_mujoco, press

from mjforce.engine.readout import read_contact
from mjforce.scenario.build import build
from mjforce.scenario.scenario import load
from mjforce.world.ik import PathIK, frame_along, solve_pose
from mjforce.world.scene import Tool, compose
from mjforce.world.surface import Cylinder, Plane, Sphere, Surface3, unit_normal
from mjforce.world.validate import TOLERANCE, compare

HOME = np.array([0.0, -1.57, 1.57, -1.57, -1.57, 0.0])  # rad: the UR5 elbow up, wrist down

SURFACES: dict[str, tuple[Surface3, np.ndarray, np.ndarray]] = {  # surface, a path's start and end
    "plane": (Plane((0.45, 0.1, 0.2), (0.0, -0.3, 1.0)), np.array([0.37, 0.1, 0.2]), np.array([0.53, 0.1, 0.2])),
    "sphere": (
        Sphere((0.5, 0.1, 0.1), 0.15),
        np.array([0.5, 0.0, 0.1 + np.sqrt(0.0125)]),
        np.array([0.5, 0.2, 0.1 + np.sqrt(0.0125)]),
    ),
    "cylinder": (
        Cylinder((0.5, 0.1, 0.05), (1.0, 0.0, 0.0), 0.15),
        np.array([0.45, 0.0, 0.05 + np.sqrt(0.0125)]),
        np.array([0.55, 0.2, 0.05 + np.sqrt(0.0125)]),
    ),
}


@cache
def _scene(kind: str, coulomb: bool = True):
    surface = SURFACES[kind][0]
    return compose("ur5", Tool("tool0", (0.0, 0.0, 0.05)), surface, [2.0] * 6, [0.5] * 6 if coulomb else [0.0] * 6)


@pytest.mark.parametrize("kind", list(SURFACES))
def test_paths_stay_on_the_surface_at_constant_speed(kind: str) -> None:
    surface, a, b = SURFACES[kind]
    curve = surface.path(a, b)
    s = np.linspace(0.0, curve.length, 201)
    x, v, acc = curve.kinematics(s, np.full_like(s, 0.3), np.full_like(s, 0.1))
    assert np.allclose(x[0], a, atol=1e-12) and np.allclose(x[-1], b, atol=1e-12)
    assert np.max(np.abs(surface.distances(x))) < 1e-12
    assert np.allclose(np.linalg.norm(v, axis=1), 0.3, rtol=1e-12)  # arc length is the parameter
    normals = np.array([surface.normal(p) for p in x])
    assert np.max(np.abs(np.sum(normals * v, axis=1))) < 1e-12  # the velocity is tangent
    # finite differences of the position give the velocity and the acceleration
    # (s(t) = s_50 + 0.3 t + 0.05 t^2 about t = 0)
    h = 1e-5
    xp, vp, _ = curve.kinematics(s[50] + 0.3 * h + 0.05 * h * h, 0.3 + 0.1 * h, 0.1)
    xm, vm, _ = curve.kinematics(s[50] - 0.3 * h + 0.05 * h * h, 0.3 - 0.1 * h, 0.1)
    assert np.allclose((xp - xm) / (2 * h), v[50], atol=1e-8)
    assert np.allclose((vp - vm) / (2 * h), acc[50], atol=1e-6)
    # the shortest way: no other path on the surface between the points is shorter than a chord
    assert curve.length >= np.linalg.norm(b - a) - 1e-12
    # the compiled normal is the Python one
    out = np.zeros(3)
    for p in x[::20]:
        unit_normal(surface.kernel_params(), p, out)
        assert np.allclose(out, surface.normal(p), atol=1e-14)
    # off the surface: closest point, distance, gradient
    p = x[100] + 0.01 * normals[100]
    assert surface.distance(p) == pytest.approx(0.01, abs=1e-12)
    assert np.allclose(surface.closest_point(p), x[100], atol=1e-12)


def test_bad_surfaces_and_paths() -> None:
    with pytest.raises(ValueError, match="normal"):
        Plane((0, 0, 0), (0, 0, 0))
    with pytest.raises(ValueError, match="radius"):
        Sphere((0, 0, 0), -1.0)
    with pytest.raises(ValueError, match="not on it"):
        SURFACES["sphere"][0].path(np.zeros(3), SURFACES["sphere"][2])
    s = Sphere((0, 0, 0), 1.0)
    with pytest.raises(ValueError, match="opposite"):
        s.path(np.array([0, 0, 1.0]), np.array([0, 0, -1.0]))


@pytest.mark.parametrize("kind", list(SURFACES))
def test_composed_scene_agrees_with_pinocchio(kind: str) -> None:
    robot = _scene(kind)
    a = compare(robot, states=20)
    assert a.ok(TOLERANCE), a
    assert robot.n == 6 and robot.contact_sensor >= 0 and robot.mj.nu == 6
    assert np.allclose(np.diag(robot.dynamics.D), 2.0) and np.allclose(robot.dynamics.coulomb, 0.5)


def _on_surface(kind: str, robot, along: float = 0.5) -> np.ndarray:
    surface, a, b = SURFACES[kind]
    curve = surface.path(a, b)
    x = curve.point(along * curve.length)
    _, v, _ = curve.kinematics(np.array(along * curve.length), np.array(1.0), np.array(0.0))
    q, err = solve_pose(robot.dynamics, x, frame_along(surface.normal(x), v), HOME)
    assert err < 1e-10
    return q


def _press(robot, q0: np.ndarray, force: float, seconds: float) -> mujoco.MjData:
    """Hold the tip on the surface with tau = g(q) - J_phi^T F (helpers.press); the last state."""
    *_, d = press(robot, q0, lambda t: force, seconds)
    return d


@pytest.mark.parametrize("kind", list(SURFACES))
def test_press_at_60_N(kind: str) -> None:
    """The same checks as the planar arm's: the contact force is the applied one within 1 %,
    the penetration at most 0.2 mm, the normal the surface's."""
    robot = _scene(kind)
    robot.mj.opt.timestep = 1e-4
    q0 = _on_surface(kind, robot)
    d = _press(robot, q0, 60.0, 0.5)
    c = read_contact(robot.mj, d, robot.surface_geom, robot.tip_geom)
    assert c.active
    assert c.normal_force_N == pytest.approx(60.0, rel=0.01)
    assert 0.0 <= c.penetration_m <= 0.2e-3
    x = robot.dynamics.tip_position(d.qpos)
    assert np.allclose(c.normal, robot.surface.normal(x), atol=1e-6)
    assert abs(robot.surface.distance(x)) <= 0.2e-3


@pytest.mark.parametrize("kind", list(SURFACES))
def test_rigid_multiplier_under_random_torques(kind: str) -> None:
    robot = _scene(kind, coulomb=False)
    robot.mj.opt.timestep = 1e-4
    d = _press(robot, _on_surface(kind, robot, 0.3), 30.0, 0.3)
    assert multiplier_matches_mujoco(robot, d, tries=40, seed=7) >= 20


def test_general_ik_matches_the_two_link_closed_form() -> None:
    sim = build(load("paper-levant-1khz"))
    task, dyn = sim.task, sim.robot.dynamics
    ik = PathIK(dyn, sim.surface, task.arc, task.reference(0.0).qd, orientation="free", dim=2)
    t = np.linspace(0.0, 10.0, 1001)
    closed = task.table(t)
    from mjforce.world.task import quintic

    s, sd, sdd = quintic(t, task.tf)
    S = task.arc.length
    q, qd, qdd = ik.along(s * S, sd * S, sdd * S)
    assert np.max(np.abs(q - closed.qd)) < 1e-9
    assert np.max(np.abs(qd - closed.qd_dot)) < 1e-8
    assert np.max(np.abs(qdd - closed.qd_ddot)) < 1e-6


@pytest.mark.parametrize("kind", list(SURFACES))
def test_ur5_ik_along_each_surface(kind: str) -> None:
    """The joint path puts the tip on the path with the stylus along the inward normal, at the
    samples and between them (the spline), and starts and ends at rest."""
    robot = _scene(kind)
    surface, a, b = SURFACES[kind]
    curve = surface.path(a, b)
    ik = PathIK(robot.dynamics, surface, curve, HOME)
    assert ik.residual < 1e-10
    s = np.linspace(0.0, curve.length, 977)  # not the samples
    q, qd, _ = ik.along(s, np.ones_like(s), np.zeros_like(s))
    for k in range(0, len(s), 61):
        x, R = robot.dynamics.tip_pose(q[k])
        assert np.linalg.norm(x - curve.point(s[k])) < 1e-7
        assert R[:, 2] @ -surface.normal(x) > 1 - 1e-9
        # qd = dq/ds at unit speed: the tip's velocity is the path's tangent
        v = robot.dynamics.tip_jacobian(q[k]) @ qd[k]
        _, tangent, _ = curve.kinematics(np.array(s[k]), np.array(1.0), np.array(0.0))
        assert np.allclose(v, tangent, atol=1e-5)
    _, qd0, qdd0 = ik.along(np.array([0.0]), np.array([0.0]), np.array([0.0]))
    assert not qd0.any() and not qdd0.any()


def test_bad_scene_keys_are_one_line_errors(tmp_path, capsys) -> None:
    from mjforce.cli import main

    cases = {
        'surface.kind="sphere"': "surface.kind: the MJCF model carries its circle",
        'robot.tool_link="tool0"': "robot.tool_link: only for a URDF robot",
        "task.q_guess=[0.0, 0.0]": "task.q_guess: only for a URDF robot",
        "task.start=[0.32, 0.06, 0.0]": "task.start: the planar arm's points are [x, y]",
    }
    for override, message in cases.items():
        out = tmp_path / "o"
        assert main(["run", "paper-levant-1khz", "--set", override, "--out", str(out), "--quiet"]) == 2
        err = capsys.readouterr().err
        assert message in err and err.count("\n") == 1, err
        assert not out.exists()
    bad = {
        "surface.centre=[0.4, 0.0]": "surface.centre: only for the MJCF planar arm",
        'robot.tool_link="nope"': "robot.tool_link: ",
        "robot.tip_radius=0.0": "robot.tip_radius: ",
        'robot.name="nope.xml"': "robot.name: nope.xml: not a URDF or MJCF file",
        "surface.radius=0.001": "surface.radius",
        "task.q_guess=[0.0, 1.0]": "task.q_guess",
        "task.start=[0.5, 0.0]": "task.start",
        "task.end=[2.0, 0.0, 0.2]": "task.end",
        'surface.kind="plane"': "surface.normal",
        "model.joint_damping=[1.0, 2.0]": "model.joint_damping",
    }
    for override, key in bad.items():
        with pytest.raises(Exception) as e:
            build(load("ur5-sphere-gpi", [override]))
        assert key in str(e.value) and "\n" not in str(e.value), (override, str(e.value))


ARM3 = """<mujoco model="arm3">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="1e-4"/>
  <default><geom contype="0" conaffinity="0"/></default>
  <worldbody>
    <body name="base" pos="0 0 0.1">
      <joint name="yaw" type="hinge" axis="0 0 1"/>
      <inertial pos="0 0 0.05" mass="2.0" diaginertia="0.01 0.01 0.005"/>
      <body name="upper" pos="0 0 0.1">
        <joint name="shoulder" type="hinge" axis="0 1 0"/>
        <inertial pos="0.15 0 0" mass="1.5" diaginertia="0.002 0.012 0.012"/>
        <geom type="capsule" fromto="0 0 0 0.3 0 0" size="0.02"/>
        <body name="fore" pos="0.3 0 0">
          <joint name="elbow" type="hinge" axis="0 1 0"/>
          <inertial pos="0.125 0 0" mass="0.8" diaginertia="0.001 0.005 0.005"/>
          <geom type="capsule" fromto="0 0 0 0.25 0 0" size="0.015"/>
          <body name="hand" pos="0.25 0 0">
            <inertial pos="0 0 0" mass="0.1" diaginertia="0.0001 0.0001 0.0001"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
"""

ARM3_PLANE = """description = "A 3-joint MJCF arm on a plane"
[robot]
name = "arm3.xml"
tool_link = "hand"
tool_offset = [0.0, 0.0, -0.05]
[model]
joint_damping = [0.5, 0.5, 0.3]
joint_coulomb = [0.1, 0.1, 0.05]
[surface]
kind = "plane"
position = [0.4, 0.0, 0.05]
normal = [0.0, 0.0, 1.0]
[simulation]
physics_dt_s = 1e-4
control_dt_s = 1e-4
record_every = 10
duration_s = 1.5
[task]
start = [0.35, -0.1, 0.05]
end = [0.35, 0.1, 0.05]
tf_s = 1.5
orientation = "free"
q_guess = [0.0, 0.8, 1.2]
[force]
profile = "constant"
value_N = 10.0
[sensors]
force_sensor = false
[estimator]
name = "gpi"
[estimator.params]
Lambda = 50.0
initial_normal = [0.0, 0.0, 1.0]
[controller]
name = "hybrid"
force_source = "estimator"
normal_source = "estimator"
[controller.params]
Kp = 1000.0
Kv = 10.0
Ki = 990.0
kFi = 0.5
"""


def test_an_mjcf_robot_on_a_plane(tmp_path) -> None:
    """Any MJCF robot: a 3-joint arm (3 joints for 3 task coordinates: eq. (18) with the square
    Jacobian), composed with a tool and a plane, checked against Pinocchio, run on both paths."""
    (tmp_path / "arm3.xml").write_text(ARM3)
    (tmp_path / "arm3-plane.toml").write_text(ARM3_PLANE)
    sc = load(str(tmp_path / "arm3-plane.toml"))
    sim = build(sc)
    assert sim.robot.n == 3 and sim.surface.dim == 3
    assert compare(sim.robot, states=20).ok(TOLERANCE)
    fast = sim.run()
    python = build(load(str(tmp_path / "arm3-plane.toml"), ['simulation.loop="python"'])).run()
    assert fast.fast_path and not python.fast_path
    assert fast.status == python.status == "ok"
    for key in fast.series:
        assert np.array_equal(fast.series[key], python.series[key], equal_nan=True), key
    m = fast.metrics
    assert m["contact_lost_s"] == 0.0 and m["rms_force_error_N"] < 2.0 and m["rms_position_error_m"] < 1e-3, m


UR5 = ["ur5-sphere-gpi", "ur5-sphere-levant", "ur5-plane-gpi", "ur5-plane-levant"]


@pytest.mark.slow
@pytest.mark.parametrize("name", UR5)
def test_ur5_built_ins_meet_the_targets(name: str) -> None:
    result = build(load(name)).run()
    m = result.metrics
    assert result.status == "ok", result.reason
    assert m["contact_lost_s"] == 0.0, m
    assert m["rms_force_error_N"] <= 2.0, m
    assert m["rms_position_error_m"] <= 1e-3, m
