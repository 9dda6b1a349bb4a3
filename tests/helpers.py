"""Small helpers the tests share."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

#: how closely a plugin's update() and its kernel agree (the Python and the fast paths)
TOL = 1e-9


def two_link_ik(p: np.ndarray, l1: float = 0.38, l2: float = 0.38) -> np.ndarray:
    """Elbow-up inverse kinematics of the planar two-link arm (independent of mjforce.world.task)."""
    x, y = p
    q2 = -np.arccos((x * x + y * y - l1 * l1 - l2 * l2) / (2 * l1 * l2))
    q1 = np.arctan2(y, x) - np.arctan2(l2 * np.sin(q2), l1 + l2 * np.cos(q2))
    return np.array([q1, q2])


def surface_point(centre: tuple[float, float], radius: float, angle_deg: float) -> np.ndarray:
    a = np.radians(angle_deg)
    return np.asarray(centre) + radius * np.array([np.cos(a), np.sin(a)])


def simulate(robot, q0, torque, seconds: float, control_dt: float = 1e-3, extra=None):
    """Step MuJoCo at its own time step with a torque held over each control period.

    ``torque(t, q, qdot) -> tau`` is called every control period; ``extra(d)`` may set
    e.g. qfrc_applied. Yields (t, q, tau_applied_last_period, d) at every control step,
    starting at t = 0 with a zero previous torque.
    """
    import mujoco

    m = robot.mj
    d = mujoco.MjData(m)
    d.qpos[:] = q0
    mujoco.mj_forward(m, d)
    sub = round(control_dt / m.opt.timestep)
    tau_prev = np.zeros(m.nu)
    for _ in range(round(seconds / control_dt) + 1):
        yield d.time, d.qpos.copy(), tau_prev, d
        tau = torque(d.time, d.qpos.copy(), d.qvel.copy())
        d.ctrl[:] = tau
        if extra is not None:
            extra(d)
        mujoco.mj_step(m, d, sub)
        tau_prev = np.asarray(tau, dtype=float).copy()
    mujoco.mj_forward(m, d)


def press(robot, q0: np.ndarray, force_of_t, seconds: float, every: int = 0):
    """Hold the tip on the surface with tau = g(q) - J_phi^T F(t); yield MuJoCo's data every N steps
    (every > 0), and the last state."""
    m, dyn, surf = robot.mj, robot.dynamics, robot.surface
    d = mujoco.MjData(m)
    d.qpos[:] = q0
    mujoco.mj_forward(m, d)
    for k in range(round(seconds / m.opt.timestep)):
        q = d.qpos.copy()
        Jphi = surf.constraint_jacobian(dyn.tip_position(q), dyn.tip_jacobian(q))
        d.ctrl[:] = dyn.gravity(q) - Jphi * force_of_t(d.time)
        mujoco.mj_step(m, d)
        if every and k % every == 0:
            yield d
    mujoco.mj_forward(m, d)
    yield d


def multiplier_matches_mujoco(robot, d, tries: int, seed: int) -> int:
    """From a pressed rest state d, add random torques (+-3 N m) and check MuJoCo's contact force
    against the rigid multiplier of eq. (1) within 2 %; the number of tries checked (a torque
    that would lift the tip off leaves nothing to compare)."""
    import pytest

    from mjforce.engine.readout import read_contact
    from mjforce.world.rigid import contact_multiplier

    tau0 = d.ctrl.copy()
    rng = np.random.default_rng(seed)
    checked = 0
    for _ in range(tries):
        tau = tau0 + rng.uniform(-3.0, 3.0, robot.n)
        d.ctrl[:] = tau
        mujoco.mj_forward(robot.mj, d)
        lam = contact_multiplier(robot.dynamics, robot.surface, d.qpos, d.qvel, tau)
        if lam < 5.0:
            continue
        c = read_contact(robot.mj, d, robot.surface_geom, robot.tip_geom)
        assert c.normal_force_N == pytest.approx(lam, rel=0.02)
        checked += 1
    return checked


def both_paths(name: str, overrides: list[str] | dict, patch=None, loops: tuple[str, ...] = ("python", "fast")):
    """The scenario run on the Python path and on the fast path: (python, fast) results.
    ``overrides`` are "key=value" strings or a dict (``mjforce.load``'s set); ``patch(sim)`` may
    change each simulation before it runs. ``loops`` may add "bindings": the fast path with
    MuJoCo's C API off (MJFORCE_MUJOCO_C=0), so no whole steps."""
    import os

    import mjforce
    from mjforce.compiled import mujoco_c
    from mjforce.scenario.build import build

    out = {}
    for loop in loops:
        key = "fast" if loop == "bindings" else loop
        if isinstance(overrides, dict):
            sc = mjforce.load(name, set={**overrides, "simulation.loop": key})
        else:
            sc = mjforce.load(name, set=[*overrides, f'simulation.loop="{key}"'])
        sim = build(sc)
        if patch is not None:
            patch(sim)
        before = os.environ.get(mujoco_c.ENV)
        os.environ[mujoco_c.ENV] = "0" if loop == "bindings" else "1"
        try:
            out[loop] = sim.run(stop=getattr(sim, "stop_rule", None))
        finally:
            if before is None:
                del os.environ[mujoco_c.ENV]
            else:
                os.environ[mujoco_c.ENV] = before
    return tuple(out[loop] for loop in loops)


def three_paths(name: str, overrides: list[str] | dict, patch=None):
    """(python, bindings, whole): the Python path, the fast path through MuJoCo's Python bindings,
    and the fast path in whole steps through its C API."""
    return both_paths(name, overrides, patch, ("python", "bindings", "fast"))


def assert_three_same(python, bindings, whole) -> None:
    """The three paths the same to the bit, metrics included (the plugins' update() and kernels
    sum in one order: mjforce.compiled.linalg), and only the last in whole steps."""
    assert_same(python, bindings)
    assert not bindings.whole_steps and whole.whole_steps
    for other in (bindings, whole):
        assert_same_bits(python, other)
        assert python.metrics == other.metrics


def assert_same_bits(a, b) -> None:
    """Two runs that ended alike, with every recorded series the same to the bit."""
    assert (a.status, a.reason, a.t_end_s) == (b.status, b.reason, b.t_end_s)
    assert a.series.keys() == b.series.keys()
    for key in a.series:
        assert np.array_equal(a.series[key], b.series[key], equal_nan=True), key


def assert_same(a, b) -> None:
    assert (a.status, a.reason) == (b.status, b.reason)
    assert not a.fast_path and b.fast_path
    assert a.series.keys() == b.series.keys()
    for key in a.series:
        x, y = a.series[key].astype(float), b.series[key].astype(float)
        assert x.shape == y.shape, key
        assert np.array_equal(np.isnan(x), np.isnan(y)), key
        if np.isfinite(x).any():
            scale = np.nanmax(np.abs(x)) or 1.0
            assert np.nanmax(np.abs(x - y)) <= TOL * scale, (key, np.nanmax(np.abs(x - y)), scale)
    for key, v in a.metrics.items():
        w = b.metrics[key]
        if isinstance(v, float):
            assert w == pytest.approx(v, rel=TOL, abs=1e-300), key
        else:
            assert w == v, key
