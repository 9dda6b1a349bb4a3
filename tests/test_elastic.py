"""Issue 34, part 3: flexible joints in the truth (mjforce.world.elastic) and the linear model
of the joint loop on them (mjforce.study.elastic_loop)."""

from __future__ import annotations

from functools import cache

import mujoco
import numpy as np
import pytest
from helpers import assert_three_same, three_paths
from scipy.linalg import expm

import mjforce
from mjforce.errors import InputError
from mjforce.scenario.build import build
from mjforce.study import elastic_loop
from mjforce.world import elastic

#: the paper's arm with elastic joints: K (N m/rad), rotor inertia (kg m^2), spring damping (N m s/rad)
K, J, D = 1e4, 0.005, 0.5
ELASTIC = {"actuators.joint_stiffness_Nm_per_rad": K, "actuators.rotor_inertia_kg_m2": J,
           "actuators.joint_damping_Nms_per_rad": D}  # fmt: skip
#: the Panda's (docs/robots.md, "Flexible joints")
PANDA = {"actuators.joint_stiffness_Nm_per_rad": 1e4, "actuators.rotor_inertia_kg_m2": 0.01,
         "actuators.joint_damping_ratio": 0.05}  # fmt: skip


@cache
def _sim(name: str = "paper-levant", **extra: object):
    return build(mjforce.load(name, set={**ELASTIC, **{k.replace("__", "."): v for k, v in extra.items()}}))


def test_the_truth_has_a_motor_per_joint_and_the_plugins_model_stays_rigid() -> None:
    sim = _sim()
    m, n = sim.robot.mj, sim.robot.n
    assert (n, m.nq, m.nv, m.nu) == (2, 4, 4, 2)
    assert elastic.check_layout(m, n) == ""
    assert sim.robot.dynamics.model.nv == n  # Pinocchio: the rigid arm
    assert [int(m.actuator_trnid[a, 0]) for a in range(m.nu)] == [2, 3]  # the torque on the motors
    d = mujoco.MjData(m)
    q = np.array([1.1, -2.0])
    d.qpos[:n] = q
    mujoco.mj_forward(m, d)
    H = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, H)
    # the links' block is the rigid model's, the motors' their rotors alone (Spong's reduced model)
    np.testing.assert_allclose(H[:n, :n], sim.robot.dynamics.mass_matrix(q), rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(H[n:, n:], np.diag([J, J]), rtol=1e-6)
    assert np.max(np.abs(H[:n, n:])) == 0.0


def test_the_spring_is_hookes_law_with_its_damper_and_holds_the_links_weight_at_rest() -> None:
    sim = _sim()
    m, n = sim.robot.mj, sim.robot.n
    d = mujoco.MjData(m)
    q = np.array([1.2, -2.1])
    saved = m.opt.disableflags
    m.opt.disableflags = saved | int(mujoco.mjtDisableBit.mjDSBL_CONTACT)  # the arm in the air
    try:
        _at_rest_and_moving(m, d, q, n)
    finally:
        m.opt.disableflags = saved


def _at_rest_and_moving(m: mujoco.MjModel, d: mujoco.MjData, q: np.ndarray, n: int) -> None:
    elastic.set_rest(m, d, q)
    mujoco.mj_forward(m, d)
    g = d.qfrc_bias[:n].copy()
    np.testing.assert_allclose(d.qpos[n:] - q, g / K, rtol=1e-9)  # the static deflection
    d.ctrl[:] = g
    mujoco.mj_forward(m, d)
    assert np.max(np.abs(d.qacc)) < 1e-9  # at rest: the motors' torque through the springs
    rng = np.random.default_rng(3)
    d.qpos[:] += rng.uniform(-0.01, 0.01, 2 * n)
    d.qvel[:] = rng.uniform(-1.0, 1.0, 2 * n)
    mujoco.mj_forward(m, d)
    stretch, rate = d.qpos[n:] - d.qpos[:n], d.qvel[n:] - d.qvel[:n]
    spring = K * stretch + D * rate
    link_damping = np.array([0.5, 0.25]) * d.qvel[:n]  # the paper model's joint damping
    np.testing.assert_allclose(d.qfrc_passive[n:], -spring, rtol=1e-12)
    np.testing.assert_allclose(d.qfrc_passive[:n], spring - link_damping, rtol=1e-12)


def test_free_motion_follows_the_linear_two_mass_model() -> None:
    """No gravity, contact or control: MuJoCo's elastic arm from a stretched spring against the
    linear model's exact solution (mjforce.study.elastic_loop.Plant), at a fine step."""
    sim = _sim()
    m, n = sim.robot.mj, sim.robot.n
    saved = (m.opt.timestep, m.opt.gravity.copy(), m.opt.disableflags, m.dof_frictionloss.copy())
    try:
        m.opt.timestep, m.opt.gravity[:] = 1e-6, 0.0
        m.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
        m.dof_frictionloss[:] = 0.0
        d = mujoco.MjData(m)
        q = np.array([1.2, -2.1])
        x0 = np.array([0.0, 0.0, 1e-3, -5e-4, 0, 0, 0, 0])  # [q, theta, q', theta'], deviations
        d.qpos[:n], d.qpos[n:] = q, q + x0[n : 2 * n]
        plant = elastic_loop.Plant(sim.robot.dynamics.mass_matrix(q), np.zeros(n), 0.0, 0.0, 1.0, np.full(n, K),
                                   np.full(n, D), np.full(n, J), np.array([0.5, 0.25]))  # fmt: skip
        A, _ = plant.continuous()
        worst = 0.0
        for k in range(1, 20001):  # 20 ms: several periods of the ~240 Hz spring modes
            mujoco.mj_step(m, d)
            if k % 1000 == 0:
                x = expm(A * k * m.opt.timestep) @ x0
                got = np.concatenate([d.qpos[:n] - q, d.qpos[n:] - q])
                worst = max(worst, float(np.max(np.abs(got - x[: 2 * n]))))
    finally:
        m.opt.timestep, m.opt.gravity[:], m.opt.disableflags, m.dof_frictionloss[:] = saved
    assert worst < 0.02 * 1e-3  # within 2 % of the stretch


def test_the_encoders_read_the_side_they_sit_on() -> None:
    for side in ("motor", "link"):
        r = _sim(actuators__encoder_side=side, simulation__duration_s=0.01, simulation__record_every=1).run()
        s = r.series
        sag = s["q_meas_rad"][0] - s["q_rad"][0]
        if side == "link":
            assert np.max(np.abs(sag)) == 0.0
        else:  # theta - q: the springs holding the links' weight (0.31 and 0.07 mrad at the start)
            m = _sim().robot.mj
            d = mujoco.MjData(m)
            elastic.set_rest(m, d, s["q_rad"][0])
            np.testing.assert_allclose(sag, d.qpos[2:] - d.qpos[:2], rtol=1e-12)
            assert np.all(np.abs(sag) > 5e-5)


@pytest.mark.slow
@pytest.mark.parametrize(
    ("name", "extra"),
    [
        ("paper-levant", ELASTIC),
        ("paper-gpi", {**ELASTIC, "actuators.encoder_side": "link"}),
        ("panda-sphere-gpi", PANDA),
        (
            "panda-sphere-levant",
            {
                **PANDA,
                "sensors.force_kind": "wrist",
                "sensors.tool_mass_kg": 1.0,
                "sensors.tool_com_m": [0.0, 0.0, 0.05],
            },
        ),
    ],
)
def test_both_loop_paths_give_the_same_bits_on_elastic_joints(name: str, extra: dict) -> None:
    runs = three_paths(name, {**extra, "simulation.duration_s": 0.3})
    assert_three_same(*runs)
    assert runs[0].status == "ok"


@pytest.mark.parametrize(
    ("extra", "key", "said"),
    [
        ({"actuators.joint_stiffness_Nm_per_rad": 1e4}, "actuators.rotor_inertia_kg_m2", "rotor inertia"),
        ({"actuators.rotor_inertia_kg_m2": 0.01}, "actuators.rotor_inertia_kg_m2", "only for elastic joints"),
        ({"actuators.encoder_side": "link"}, "actuators.encoder_side", "only for elastic joints"),
        ({**ELASTIC, "actuators.joint_damping_ratio": 0.1}, "actuators.joint_damping_ratio", "once"),
        (
            {**ELASTIC, "actuators.joint_stiffness_Nm_per_rad": [1e4, 1e4, 1e4]},
            "actuators.joint_stiffness_Nm_per_rad",
            "3 values for 2 joints",
        ),
        (
            {**ELASTIC, "actuators.joint_stiffness_Nm_per_rad": 3e4},
            "actuators.joint_stiffness_Nm_per_rad",
            "too stiff to integrate faithfully",
        ),
        ({**ELASTIC, "actuators.rotor_inertia_kg_m2": -1.0}, "actuators.rotor_inertia_kg_m2", "> 0"),
        ({**ELASTIC, "actuators.encoder_side": "wrist"}, "actuators.encoder_side", "one of"),
    ],
)
def test_bad_elastic_input_is_one_line_naming_the_key(extra: dict, key: str, said: str) -> None:
    with pytest.raises(InputError) as e:
        build(mjforce.load("paper-levant", set=extra))
    msg = str(e.value)
    assert key in msg and said in msg and "\n" not in msg


def test_mjforce_run_refuses_a_missing_rotor_inertia_in_one_line(tmp_path) -> None:
    import subprocess
    import sys

    from mjforce.scenario.scenario import resolve

    path = tmp_path / "s.toml"
    path.write_text(resolve("paper-levant").read_text() + "\n[actuators]\njoint_stiffness_Nm_per_rad = 1e4\n")
    r = subprocess.run([sys.executable, "-m", "mjforce", "run", str(path), "--out", str(tmp_path / "o")],
                       capture_output=True, text=True)  # fmt: skip
    assert r.returncode != 0 and "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and "s.toml" in r.stderr and "rotor_inertia_kg_m2" in r.stderr


def test_the_damping_ratio_gives_d_from_the_motor_s_own_mode_and_keeps_it_at_other_stiffnesses() -> None:
    ej = elastic.ElasticJoints.from_ratio((1e4, 4e4), (0.05, 0.1), (0.01, 0.01))
    np.testing.assert_allclose(ej.damping_Nms_per_rad, [2 * 0.05 * 10.0, 2 * 0.1 * 20.0])
    other = ej.with_stiffness((1e6, 1e6))
    np.testing.assert_allclose(other.damping_Nms_per_rad, [2 * 0.05 * 100.0, 2 * 0.1 * 100.0])
    fixed = elastic.ElasticJoints((1e4,), (0.5,), (0.01,)).with_stiffness((1e6,))
    assert fixed.damping_Nms_per_rad == (0.5,)


@pytest.mark.slow
def test_the_linear_model_predicts_where_mujoco_s_loop_turns_unstable() -> None:
    """The hybrid law's joint loop with motor-side encoders and a backward-difference velocity at
    2 kHz: the model has it unstable at K = 3e4 N m/rad and stable at 1e4; the simulated runs
    (the physics at 20 us, ten steps a period) diverge and hold accordingly."""
    base = {**ELASTIC, "estimator.name": "finite-difference", "estimator.params": {},
            "simulation.control_dt_s": 5e-4, "simulation.physics_dt_s": 2e-5, "simulation.duration_s": 2.0}  # fmt: skip
    got = {}
    for stiffness in (1e4, 3e4):
        sim = build(mjforce.load("paper-levant", set={**base, "actuators.joint_stiffness_Nm_per_rad": stiffness}))
        got[stiffness] = (elastic_loop.worst_radius(sim, stiffness, "difference"), sim.run().status)
    assert got[1e4][0] < 1.0 and got[1e4][1] == "ok"
    assert got[3e4][0] > 1.02 and got[3e4][1] == "diverged"


@pytest.mark.slow
def test_the_gpi_observer_s_linear_loop_predicts_the_gpi_scheme_s_failure_on_soft_joints() -> None:
    """GPI (Lambda = 50) on motor-side encoders, its rigid model driven by the motors' angles: the
    linearised loop is unstable at K = 1e3 N m/rad and stable at 3e3, as the runs are."""
    base = {"actuators.rotor_inertia_kg_m2": J, "actuators.joint_damping_ratio": 0.05,
            "simulation.physics_dt_s": 2e-5, "simulation.duration_s": 3.0}  # fmt: skip
    for stiffness, stable in ((1e3, False), (3e3, True)):
        sim = build(mjforce.load("gpi-lambda50", set={**base, "actuators.joint_stiffness_Nm_per_rad": stiffness}))
        r = elastic_loop.worst_radius(sim, stiffness, "gpi")
        result = sim.run()
        assert (r <= 1.0 + elastic_loop.MARGINAL) == stable
        assert (result.status == "ok" and result.metrics["contact_lost_s"] == 0.0) == stable


@pytest.mark.slow
def test_the_deflection_compensation_brings_the_panda_s_links_onto_the_plan() -> None:
    """Motor encoders at K = 1e4 N m/rad (Levant with an L its motors can follow): holding the
    motors on the plan leaves the links off it by the springs' deflection; the hybrid law's
    deflection compensation (the elastic model's only use) meets the targets, on both loop paths."""
    base = {**PANDA, "estimator.params.lipschitz": 1e10, "simulation.duration_s": 4.0}
    plain = build(mjforce.load("panda-sphere-levant", set=base)).run()
    runs = three_paths("panda-sphere-levant", {**base, "controller.params.deflection_compensation": True})
    assert_three_same(*runs)
    assert plain.metrics["rms_position_error_m"] > 1e-3  # the deflection: past the target
    m = runs[0].metrics
    assert runs[0].status == "ok" and m["contact_lost_s"] == 0.0
    assert m["rms_position_error_m"] < 0.2e-3 and m["rms_force_error_N"] < 0.5


@pytest.mark.parametrize("extra", [{}, {**ELASTIC, "actuators.encoder_side": "link"}])
def test_the_deflection_compensation_needs_elastic_joints_read_on_the_motor_side(extra: dict) -> None:
    with pytest.raises(InputError, match="deflection_compensation needs elastic joints"):
        build(mjforce.load("paper-levant", set={**extra, "controller.params.deflection_compensation": True}))


def test_mujoco_s_step_leads_the_spring_s_phase_enough_to_stabilise_a_loop_at_a_coarse_step() -> None:
    """Why springs with omega h > 0.2 are refused (mjforce.world.elastic.STEP_MARGIN): the paper's
    arm in the air (no gravity, contact or Coulomb friction), K = 3e4 N m/rad, J = 0.005 kg m^2, a
    motor-side PD with a backward-difference velocity at 2 kHz. The linear model has it unstable;
    MuJoCo's own step agrees at h = 20 us (omega h = 0.05) and makes it decay at 0.1 ms (0.25)."""
    from mjforce.world.model import PAPER_MODEL

    stiffness, T = 3e4, 5e-4
    Kp, Kv = np.full(2, 1850.0), np.full(2, 9.0)
    q0 = np.array([1.3, -2.2])
    amplitude = {}
    for h in (1e-4, 2e-5):
        spec = mujoco.MjSpec.from_file(str(PAPER_MODEL))
        for j in spec.joints:
            j.frictionloss = 0.0
        spec.option.gravity = [0.0, 0.0, 0.0]
        elastic.add_motors(spec, elastic.ElasticJoints((stiffness,) * 2, (0.0, 0.0), (J, J)))
        m = spec.compile()
        m.opt.timestep = h
        m.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
        d = mujoco.MjData(m)
        d.qpos[:2], d.qpos[2:] = q0, q0 + np.array([1e-4, 0.0])
        prev = d.qpos[2:].copy()
        for _ in range(int(0.1 / T)):
            y = d.qpos[2:].copy()
            d.ctrl[:] = -Kp * (y - q0) - Kv * (y - prev) / T
            prev = y
            for _ in range(round(T / h)):
                mujoco.mj_step(m, d)
        amplitude[h] = float(np.max(np.abs(d.qpos[2:] - q0)))
        H = np.zeros((4, 4))
        d2 = mujoco.MjData(m)
        d2.qpos[:2] = q0
        mujoco.mj_forward(m, d2)
        mujoco.mj_fullM(m, d2, H)
    plant = elastic_loop.Plant(H[:2, :2], np.zeros(2), 0.0, 0.0, 1.0, np.full(2, stiffness), np.zeros(2),
                               np.full(2, J), np.array([0.5, 0.25]))  # fmt: skip
    assert elastic_loop.radius(plant, Kp, Kv, T, True, "difference") > 1.02
    assert amplitude[2e-5] > 1e-3  # grown tenfold from the 1e-4 rad start in 0.1 s
    assert amplitude[1e-4] < 1e-5  # decayed
