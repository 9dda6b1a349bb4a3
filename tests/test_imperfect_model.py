"""Issue 19: model error (mjforce.world.model_error). The model the plugins see differs from the truth;
a payload is the truth's; the GPI force estimate's bias from a payload follows J^-T Delta g."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from mjforce.errors import InputError
from mjforce.scenario import scenario
from mjforce.scenario.build import build, load_model, model_error_of
from mjforce.world import model_error


def _mujoco_terms(mj: mujoco.MjModel, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """MuJoCo's H and g (qfrc_bias at rest; joint damping does not enter it) at q."""
    d = mujoco.MjData(mj)
    d.qpos[:] = q
    mujoco.mj_forward(mj, d)
    H = np.zeros((mj.nv, mj.nv))
    mujoco.mj_fullM(mj, d, H)
    return H, d.qfrc_bias.copy()


@pytest.mark.parametrize(
    ("name", "offset"), [("paper-levant", (0.0, 0.0, 0.0)), ("ur5-sphere-levant", (0.01, -0.02, 0.03))]
)
def test_mujoco_payload_matches_the_analytic_one(name: str, offset: tuple[float, float, float]) -> None:
    """add_payload (MuJoCo's compiled model) and with_payload (Pinocchio) are the same arm."""
    sc = scenario.load(name)
    robot = load_model(sc)
    model_error.add_payload(robot.mj, robot.tip_site, 0.3, offset)
    truth = model_error.with_payload(robot.dynamics, 0.3, offset)
    rng = np.random.default_rng(0)
    for _ in range(5):
        q = rng.uniform(-2.0, 2.0, robot.n)
        H, g = _mujoco_terms(robot.mj, q)
        assert np.allclose(H, truth.mass_matrix(q), rtol=1e-10, atol=1e-12)
        assert np.allclose(g, truth.gravity(q), rtol=1e-10, atol=1e-10)
        assert not np.allclose(H, robot.dynamics.mass_matrix(q), rtol=1e-6)  # the payload is there


def test_the_model_changes_and_the_truth_does_not() -> None:
    exact = build(scenario.load("gpi-lambda50"))
    err = build(scenario.load("gpi-lambda50", ["model_error.mass_scale=1.1", "model_error.inertia_scale=1.1",
                                                "model_error.joint_damping=[1.0, 0.5]"]))  # fmt: skip
    q = exact.q0
    # H is linear in the inertias, g in the masses: both scale by 1.1; MuJoCo's model is untouched
    assert np.allclose(err.robot.dynamics.mass_matrix(q), 1.1 * exact.robot.dynamics.mass_matrix(q), rtol=1e-12)
    assert np.allclose(err.robot.dynamics.gravity(q), 1.1 * exact.robot.dynamics.gravity(q), rtol=1e-12)
    assert np.array_equal(np.diag(err.robot.dynamics.D), [1.0, 0.5])
    assert np.array_equal(err.robot.mj.body_mass, exact.robot.mj.body_mass)
    assert np.array_equal(err.robot.mj.dof_damping, exact.robot.mj.dof_damping)
    assert err.estimator.context.dynamics is err.robot.dynamics  # what the plugins see


def test_com_offset_moves_the_model_gravity() -> None:
    exact = build(scenario.load("gpi-lambda50"))
    moved = build(scenario.load("gpi-lambda50", ["model_error.com_offset_m=[0.01, 0.0, 0.0]"]))
    q = exact.q0
    # each link's centre of mass 1 cm further along it: joint 2's gravity torque grows by m2 g 0.01 cos(q1 + q2)
    dg = moved.robot.dynamics.gravity(q) - exact.robot.dynamics.gravity(q)
    m2 = exact.robot.dynamics.model.inertias[2].mass
    assert dg[1] == pytest.approx(m2 * 9.81 * 0.01 * np.cos(q[0] + q[1]), rel=1e-9)


def test_bad_model_error_keys_name_the_key() -> None:
    with pytest.raises(InputError, match=r"model_error\.mass_scale: one number or one per link \(2\), got 3"):
        build(scenario.load("paper-levant", ["model_error.mass_scale=[1.0, 1.0, 1.0]"]))
    with pytest.raises(InputError, match=r"model_error\.payload_kg: must be >= 0"):
        scenario.load("paper-levant", ["model_error.payload_kg=-0.2"])
    with pytest.raises(InputError, match=r"model_error\.joint_damping: one value per joint \(2\)"):
        build(scenario.load("paper-levant", ["model_error.joint_damping=[1.0]"]))


def test_an_exact_model_is_bit_identical() -> None:
    """Every model_error key at its default is the model as it was, to the bit."""
    sets = ["simulation.duration_s=0.3"]
    a = build(scenario.load("gpi-lambda50", sets)).run()
    b = build(scenario.load("gpi-lambda50", [*sets, "model_error.mass_scale=1.0", "model_error.payload_kg=0"])).run()
    for key, x in a.series.items():
        assert np.array_equal(x, b.series[key], equal_nan=True), key


@pytest.mark.slow
def test_gpi_force_bias_from_an_unknown_payload_is_predicted() -> None:
    """Issue 19's target: GPI (gpi-lambda50) with a 0.2 kg payload its model does not know, on the
    paper's path. The force estimate's bias over [1 s, 10 s], predicted by -n . J^-T Delta g along
    the run's postures, against the measured estimate minus MuJoCo's force: within 10 %."""
    sc = scenario.load("gpi-lambda50", ["model_error.payload_kg=0.2"])
    sim = build(sc)
    r = sim.run()
    s = r.series
    window = s["t_s"] >= sc["simulation.t_eval_s"]
    err = model_error_of(sc)
    truth = model_error.with_payload(load_model(sc).dynamics, err.payload_kg, err.payload_offset_m)
    predicted = model_error.mean_force_bias_N(truth, sim.robot.dynamics, s["q_rad"][window], s["normal"][window])
    measured = np.mean((s["force_hat_N"] - s["force_N"])[window])
    assert predicted < -1.0  # the payload's weight read as a pull off the surface
    assert measured == pytest.approx(predicted, rel=0.1)
    assert r.metrics["contact_lost_s"] == 0.0
