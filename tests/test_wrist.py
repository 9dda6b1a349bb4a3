"""Issue 34, part 2: the wrist force/torque sensor, its tool, the tool's identification at rest
and its compensation (mjforce.instruments.wrist)."""

from __future__ import annotations

from functools import cache

import mujoco
import numpy as np
import pytest
from helpers import assert_three_same, three_paths

import mjforce
from mjforce.errors import InputError
from mjforce.instruments.wrist import N_PARAMS, ToolEstimate, Wrist, compensated
from mjforce.scenario.build import build
from mjforce.world.scene import Tool, compose
from mjforce.world.surface import Sphere
from mjforce.world.validate import compare

Q0 = np.array([0.0, 0.3, 0.0, -1.8, 0.0, 2.1, 0.785])  # rad: the Panda built-ins' start
TOOL = {"sensors.force_sensor": True, "sensors.force_kind": "wrist", "sensors.tool_mass_kg": 1.0,
        "sensors.tool_com_m": [0.0, 0.0, 0.05]}  # fmt: skip
NO_TOOL = ToolEstimate(0.0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))  # a massless tool, no bias
#: a sensor as data sheets give them: noise, a start bias, its random walk, a warm-up, 1 kHz
REALISTIC = {"sensors.noise": "gaussian", "sensors.force_noise_N": 0.1, "sensors.force_bias_N": 2.0,
             "sensors.force_bias_drift_N_per_sqrt_s": 0.01, "sensors.force_thermal_drift_N": 0.3,
             "sensors.force_sample_rate_hz": 1000.0}  # fmt: skip


@cache
def _panda(mass: float = 1.0, com: tuple[float, float, float] = (0.0, 0.0, 0.05)):
    wrist = Wrist(tool_mass_kg=mass, tool_com_m=com)
    return compose("panda", Tool("panda_link8", (0.0, 0.0, 0.1034)), Sphere((0.5, 0.1, 0.1), 0.15), [0.1] * 7,
                   [0.3] * 7, wrist=wrist)  # fmt: skip


def _held(robot, q: np.ndarray) -> mujoco.MjData:
    """MuJoCo's data at q, at rest, the motors holding the arm still (contacts off)."""
    m, d = robot.mj, mujoco.MjData(robot.mj)
    saved = m.opt.disableflags
    m.opt.disableflags = saved | int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
    d.qpos[:] = q
    mujoco.mj_forward(m, d)
    d.ctrl[:] = d.qfrc_bias
    mujoco.mj_forward(m, d)
    m.opt.disableflags = saved
    assert np.max(np.abs(d.qacc)) < 1e-9  # held still: no inertial force in the reading
    return d


def test_at_rest_the_sensor_reads_the_tool_s_weight_and_both_engines_carry_the_tool() -> None:
    robot = _panda()
    assert compare(robot, states=30).worst() <= 1e-12
    assert sum(i.mass for i in robot.dynamics.model.inertias) == pytest.approx(17.451901 + 1.0, abs=1e-9)
    for q in (Q0, Q0 + np.array([0.2, -0.1, 0.3, 0.2, -0.4, 0.3, 0.5])):
        d = _held(robot, q)
        R = d.site_xmat[robot.ft_site].reshape(3, 3)
        g_s = R.T @ robot.mj.opt.gravity
        F, tau = d.sensordata[robot.ft_sensor : robot.ft_sensor + 3], d.sensordata[robot.ft_sensor + 3 :][:3]
        # the flange holds the tool up: F = -m g_s; and the weight's moment about the sensor
        assert np.allclose(F, -1.0 * g_s, atol=1e-9)
        assert np.allclose(tau, np.cross(g_s, 1.0 * np.array([0.0, 0.0, 0.05])), atol=1e-9)


def test_the_identification_at_rest_finds_the_tool_and_the_bias() -> None:
    robot = _panda(1.0, (0.01, -0.02, 0.05))
    exact = Wrist(tool_mass_kg=1.0, tool_com_m=(0.01, -0.02, 0.05), bias_N=2.0)
    est = exact.identify(robot.mj, robot.ft_sensor, robot.ft_site, Q0, seed=0).estimate
    assert est.mass_kg == pytest.approx(1.0, abs=1e-9)
    assert np.allclose(est.com_m, (0.01, -0.02, 0.05), atol=1e-9)
    assert np.allclose(est.bias_force_N, 2.0, atol=1e-9) and np.allclose(est.bias_torque_Nm, 0.0, atol=1e-9)
    # with 0.5 N of uniform noise per axis, averaged over 100 readings at each of 9 postures
    noisy = Wrist(tool_mass_kg=1.0, tool_com_m=(0.01, -0.02, 0.05), bias_N=2.0, noise_N=0.5)
    est = noisy.identify(robot.mj, robot.ft_sensor, robot.ft_site, Q0, seed=0).estimate
    sigma = 0.5 / np.sqrt(3) / np.sqrt(100)  # one averaged reading's noise, N
    assert abs(est.mass_kg - 1.0) < 5 * sigma / 9.81
    assert np.max(np.abs(np.subtract(est.bias_force_N, 2.0))) < 5 * sigma
    assert np.linalg.norm(np.subtract(est.com_m, (0.01, -0.02, 0.05))) < 5e-3


def test_a_given_tool_s_mass_error_shows_as_it_turns_from_the_tare() -> None:
    """Given, the bias is tared at the start posture: the compensation's error is then
    (m^ - m)(g_s,z - g_s0,z), zero at the tare and growing as the sensor turns."""
    robot = _panda()
    given = Wrist(tool_mass_kg=1.0, tool_com_m=(0.0, 0.0, 0.05), compensation="given", mass_error_kg=0.1)
    w = given.identify(robot.mj, robot.ft_sensor, robot.ft_site, Q0, seed=0)
    g = np.asarray(robot.mj.opt.gravity)
    g0 = _held(robot, Q0).site_xmat[robot.ft_site].reshape(3, 3).T @ g
    for q in (Q0, Q0 + np.array([0.0, 0.0, 0.0, 0.0, 0.5, 0.4, 0.0])):
        d = _held(robot, q)
        part = w.params(1e-3)
        ft, xmat = d.sensordata[robot.ft_sensor : robot.ft_sensor + 6].copy(), d.site_xmat[robot.ft_site].copy()
        f = compensated(part, ft, xmat, np.zeros(6), 0)
        g_s = d.site_xmat[robot.ft_site].reshape(3, 3).T @ g
        assert f == pytest.approx(0.1 * (g_s[2] - g0[2]), abs=1e-9)  # no contact: f is the error


def test_the_bias_random_walk_grows_as_sigma_sqrt_t_and_the_warm_up_as_its_exponential() -> None:
    """The measured force of a massless, untouched tool is the bias drift alone: over 2000
    independent walks its variance after k steps is sigma^2 k dt (within 10 %), and the warm-up
    is A (1 - exp(-t / tau)) to the last bit of its formula."""
    sigma, dt, steps, walks = 0.5, 1e-3, 400, 2000
    w = Wrist(bias_drift_N_per_sqrt_s=sigma, estimate=NO_TOOL)
    rng = np.random.default_rng(7)
    eye, zero = np.eye(3).ravel(), np.zeros(6)
    finals = np.empty(walks)
    for n in range(walks):
        part = w.params(1e-3)
        draws = np.column_stack([rng.standard_normal((steps + 1, 3)), np.zeros((steps + 1, 3))])
        for k in range(steps + 1):
            f = compensated(part, zero, eye, draws[k], k)
        finals[n] = f
    assert np.var(finals) == pytest.approx(sigma**2 * steps * dt, rel=0.1)
    warm = Wrist(thermal_drift_N=0.3, thermal_time_s=2.0, estimate=NO_TOOL)
    part = warm.params(1e-3)
    for k in (0, 10, 1000, 5000):
        assert compensated(part, zero, eye, np.zeros(6), k) == pytest.approx(
            0.3 * (1 - np.exp(-k * dt / 2.0)), abs=1e-15
        )


def test_the_sample_rate_holds_the_reading_and_its_noise_between_samples() -> None:
    w = Wrist(sample_rate_hz=100.0, noise_N=0.5, estimate=NO_TOOL)
    part = w.params(1e-3)
    assert w.hold_steps(1e-3) == 10
    eye, rng = np.eye(3).ravel(), np.random.default_rng(3)
    out = []
    for k in range(25):
        draws = np.concatenate([np.zeros(3), rng.uniform(-1.0, 1.0, 3)])  # fresh noise every step
        out.append(compensated(part, np.array([0.0, 0.0, float(k), 0.0, 0.0, 0.0]), eye, draws, k))
    for k in range(25):  # the value sampled at the step's sample, noise and all
        assert out[k] == out[10 * (k // 10)]
        assert abs(out[k] - 10 * (k // 10)) <= 0.5
    assert len(set(out)) == 3
    assert part[N_PARAMS + 6] == pytest.approx(-out[20], abs=1e-12)  # the held world vector, on the tip
    with pytest.raises(ValueError, match="whole number"):
        Wrist(sample_rate_hz=300.0).hold_steps(1e-3)


def test_the_identification_refuses_postures_that_do_not_turn_the_sensor(monkeypatch) -> None:
    from mjforce.instruments import wrist

    robot = _panda()
    monkeypatch.setattr(wrist, "IDENTIFY_TURN_RAD", 0.0)  # nine times the same posture: the mass is the bias
    with pytest.raises(ValueError, match="do not turn the sensor enough"):
        Wrist(tool_mass_kg=1.0).identify(robot.mj, robot.ft_sensor, robot.ft_site, Q0, seed=0)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["panda-sphere-levant", "panda-sphere-gpi", "ur5-sphere-levant", "ur5-sphere-gpi"])
@pytest.mark.parametrize("sensor", ["ideal", "realistic"])
def test_a_1_kg_tool_identified_at_rest_is_compensated_within_0_2_N_while_sliding(name: str, sensor: str) -> None:
    """The issue's target: a 1 kg tool, its centre of mass 5 cm out, identified at rest; the
    compensation's error (the measured force against the truth's, rms_force_measurement_error_N)
    at most 0.2 N while sliding on the Panda and the UR5, and both schemes meet the targets (the
    UR5's, with the tool's weight, fed forward as the Panda's is)."""
    sets = {**TOOL, **(REALISTIC if sensor == "realistic" else {})}
    if name.startswith("ur5"):
        sets["controller.params.gravity_feedforward"] = True
    sim = build(mjforce.load(name, set=sets))
    r = sim.run()
    m = r.metrics
    assert r.status == "ok", r.reason
    assert m["rms_force_measurement_error_N"] <= 0.2, m
    assert m["contact_lost_s"] == 0.0 and m["rms_force_error_N"] <= 2.0 and m["rms_position_error_m"] <= 1e-3, m
    d = sim.config.wrist.describe()
    assert abs(d["mass_error_kg"]) < 0.01 and d["com_error_m"] < 5e-3, d  # reported, not used by the force


def test_a_wrist_sensor_runs_the_same_on_the_three_paths() -> None:
    a, b, c = three_paths("panda-sphere-levant", {**TOOL, **REALISTIC, "simulation.duration_s": 0.3})
    assert a.status == "ok" and a.metrics["rms_force_measurement_error_N"] > 0
    assert_three_same(a, b, c)


@pytest.mark.parametrize(
    ("name", "sets", "said"),
    [
        ("paper-levant", {"sensors.force_kind": "wrist"}, "sensors.force_kind: a wrist sensor needs a URDF robot"),
        ("panda-sphere-gpi", {"sensors.force_kind": "wrist"}, "sensors.force_kind: 'wrist' is a force sensor"),
        ("panda-sphere-levant", {"sensors.force_kind": "wirst"}, "sensors.force_kind: must be one of"),
        ("panda-sphere-levant", {"sensors.tool_mass_kg": 1.0}, "sensors.tool_mass_kg: only for sensors.force_kind"),
        ("panda-sphere-levant", {"sensors.force_kind": "wrist", "sensors.tool_mass_kg": -1.0}, "must be >= 0"),
        (
            "panda-sphere-levant",
            {**TOOL, "sensors.tool_compensation": "given", "sensors.tool_mass_error_kg": -2.0},
            "sensors.tool_mass_error_kg: the given mass would be below 0 kg",
        ),
        ("panda-sphere-levant", {**TOOL, "sensors.force_thermal_time_s": 0.0}, "sensors.force_thermal_time_s"),
        (
            "panda-sphere-levant",
            {**TOOL, "sensors.force_sample_rate_hz": 3000.0},
            "sensors.force_sample_rate_hz: must divide the control rate",
        ),
    ],
)
def test_bad_wrist_keys_are_one_line_errors(name: str, sets: dict, said: str) -> None:
    with pytest.raises(InputError) as e:
        build(mjforce.load(name, set=sets))
    assert said in str(e.value) and "\n" not in str(e.value)
