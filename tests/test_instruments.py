"""Issue 12: each sensor and actuator effect against its definition (mjforce.instruments)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mjforce.compiled import signals as S
from mjforce.compiled.signals import Layout
from mjforce.instruments.actuators import Actuators, apply, command
from mjforce.instruments.sensors import Sensors, measure
from mjforce.scenario.build import build
from mjforce.scenario.scenario import load

SHORT = ["simulation.duration_s=0.5"]


def _run(name: str = "paper-levant-1khz", *overrides: str, must_hold: bool = True):
    r = build(load(name, [*SHORT, *overrides])).run()
    assert r.status == "ok" or not must_hold, r.reason
    return r.series


def _measure_sequence(sensors: Sensors, q: np.ndarray, f: np.ndarray, dt: float = 1e-3, seed: int = 0):
    """Feed the sensor models the true q (k x n) and f (k) step by step; return what comes out."""
    k, n = q.shape
    lay = Layout(n, 2)
    bus, params, state = lay.new(), sensors.params(n, dt), sensors.state(n)
    rng = np.random.default_rng(seed)
    noise = rng.standard_normal((k, n + 1)) if sensors.noise == "gaussian" else rng.uniform(-1, 1, (k, n + 1))
    out_q, out_f = np.empty((k, n)), np.empty(k)
    for i in range(k):
        lay.view(bus, S.Q)[:] = q[i]
        bus[lay.offsets[S.F]] = f[i]
        measure(bus, lay.offsets, params, state, noise, i, lay.view(bus, S.Q), bus[lay.offsets[S.F]])
        out_q[i], out_f[i] = lay.view(bus, S.Q_MEAS), bus[lay.offsets[S.F_MEAS]]
    return out_q, out_f


def test_encoder_quantization_is_within_half_a_count_and_on_the_grid() -> None:
    s = _run("paper-levant-1khz", "sensors.encoder_counts_per_rev=4096")
    step = 2 * math.pi / 4096
    err = s["q_meas_rad"] - s["q_rad"]
    assert np.max(np.abs(err)) <= step / 2 + 1e-15
    counts = s["q_meas_rad"] / step
    np.testing.assert_allclose(counts, np.round(counts), atol=1e-9)
    assert np.max(np.abs(err)) > step / 4  # it does quantize


def test_per_joint_counts() -> None:
    q = np.array([[0.1234567, -0.7654321]])
    out, _ = _measure_sequence(Sensors(encoder_counts_per_rev=(1000.0, 0.0)), q, np.zeros(1))
    assert out[0, 0] == pytest.approx(round(0.1234567 / (2 * math.pi / 1000)) * 2 * math.pi / 1000)
    assert out[0, 1] == q[0, 1]


@pytest.mark.parametrize("d", [1, 3])
def test_a_delay_of_d_shifts_the_measurements_by_d_samples(d: int) -> None:
    # three periods of delay destabilise this tuning (the run may diverge): the shift holds regardless
    s = _run(
        "paper-levant-1khz", f"sensors.position_delay_steps={d}", f"sensors.force_delay_steps={d}", must_hold=False
    )
    assert len(s["t_s"]) > 50
    np.testing.assert_array_equal(s["q_meas_rad"][d:], s["q_rad"][:-d])
    np.testing.assert_array_equal(s["force_meas_N"][d:], s["force_N"][:-d])
    np.testing.assert_array_equal(s["q_meas_rad"][:d], np.repeat(s["q_rad"][:1], d, axis=0))  # the first, held


def test_the_force_low_pass_matches_its_exact_step_response() -> None:
    dt, fc, k0 = 1e-3, 40.0, 5
    f = np.zeros(60)
    f[k0:] = 10.0
    _, y = _measure_sequence(Sensors(force_bandwidth_hz=fc), np.zeros((60, 2)), f, dt)
    a = math.exp(-2 * math.pi * fc * dt)
    m = np.arange(60 - k0)
    np.testing.assert_allclose(y[k0:], 10.0 * (1 - a ** (m + 1)), rtol=1e-12)
    assert np.all(y[:k0] == 0.0)
    # samples of the continuous response 1 - exp(-t / T), T = 1 / (2 pi fc), at t = (m + 1) dt
    np.testing.assert_allclose(y[k0:], 10.0 * (1 - np.exp(-(m + 1) * dt * 2 * math.pi * fc)), rtol=1e-12)


def test_force_saturation_and_resolution() -> None:
    s = _run("paper-levant-1khz", "sensors.force_range_N=15", "sensors.force_resolution_N=0.25")
    fm = s["force_meas_N"]
    assert np.max(np.abs(fm)) <= 15.0 and np.any(fm == 15.0)  # never exceeded, and reached
    np.testing.assert_allclose(fm / 0.25, np.round(fm / 0.25), atol=1e-9)
    inside = s["force_N"] < 14.8
    assert np.max(np.abs(fm - s["force_N"])[inside]) <= 0.125 + 1e-12


def test_bias_shifts_the_mean() -> None:
    s = _run("paper-levant-1khz", "sensors.force_bias_N=1.5")
    np.testing.assert_allclose(s["force_meas_N"] - s["force_N"], 1.5, atol=1e-12)


def test_gaussian_noise_has_the_sigma_asked_for() -> None:
    k = 20000
    q = np.zeros((k, 2))
    out_q, out_f = _measure_sequence(
        Sensors(noise="gaussian", position_noise_rad=1e-3, force_noise_N=0.05), q, np.full(k, 20.0)
    )
    # the sample sigma of 20000 draws is within 3 % of sigma (its standard error is 0.5 %)
    assert np.std(out_q) == pytest.approx(1e-3, rel=0.03)
    assert np.std(out_f - 20.0) == pytest.approx(0.05, rel=0.03)
    assert abs(np.mean(out_f - 20.0)) < 3 * 0.05 / math.sqrt(k)
    uni, _ = _measure_sequence(Sensors(position_noise_rad=1e-3), q[:5000], np.zeros(5000))
    assert np.max(np.abs(uni)) <= 1e-3 and np.std(uni) == pytest.approx(1e-3 / math.sqrt(3), rel=0.05)


def test_the_noise_does_not_depend_on_the_estimator_or_controller() -> None:
    noisy = ['sensors.noise="gaussian"', "sensors.position_noise_rad=1e-5", "sensors.force_noise_N=0.05"]
    a = _run("paper-levant-1khz", *noisy)
    b = _run("paper-levant-1khz", *noisy, "estimator.name=truth")
    c = _run("paper-levant-1khz", *noisy, "controller.params.Kv=5.0")
    for s in (b, c):
        np.testing.assert_allclose(s["q_meas_rad"] - s["q_rad"], a["q_meas_rad"] - a["q_rad"], rtol=0, atol=1e-15)
        np.testing.assert_allclose(s["force_meas_N"] - s["force_N"], a["force_meas_N"] - a["force_N"], atol=1e-12)
    assert not np.array_equal(a["q_rad"], c["q_rad"])  # the runs differ, the noise does not
    again = _run("paper-levant-1khz", *noisy)
    for key in a:
        np.testing.assert_array_equal(a[key], again[key])


def test_torque_saturation_is_never_exceeded_and_is_reached() -> None:
    s = _run("paper-levant-1khz", "actuators.torque_limit_Nm=[3.0, 1.0]")
    lim = np.array([3.0, 1.0])
    assert np.all(np.abs(s["tau_applied_Nm"]) <= lim)
    assert np.all(np.any(np.abs(s["tau_applied_Nm"]) == lim, axis=0))
    over = np.abs(s["tau_Nm"]) > lim
    np.testing.assert_array_equal(
        s["tau_applied_Nm"][over], np.sign(s["tau_Nm"][over]) * np.broadcast_to(lim, over.shape)[over]
    )


def _actuate(act: Actuators, taus: np.ndarray, substeps: int, h: float) -> np.ndarray:
    """Commands (k x n) through the motor models: the torque at every physics step."""
    k, n = taus.shape
    lay = Layout(n, 2)
    bus, params, state, ctrl = lay.new(), act.params(n, h), act.state(n), np.zeros(n)
    out = []
    for i in range(k):
        lay.view(bus, S.TAU)[:] = taus[i]
        command(bus, lay.offsets, params, state)
        for s in range(substeps):
            apply(bus, lay.offsets, params, state, ctrl, s == 0)
            out.append(ctrl.copy())
    return np.array(out)


def test_the_actuator_lag_matches_its_time_constant() -> None:
    fa, h = 20.0, 1e-4
    taus = np.zeros((30, 1))
    taus[2:] = 4.0
    applied = _actuate(Actuators(bandwidth_hz=fa), taus, 10, h)[:, 0]
    t = np.arange(len(applied) - 20) * h  # from the first physics step of the step's period
    np.testing.assert_allclose(applied[20:], 4.0 * (1 - np.exp(-2 * math.pi * fa * t)), rtol=1e-9, atol=1e-12)
    T = 1 / (2 * math.pi * fa)  # 63 % after one time constant
    assert applied[20 + round(T / h)] == pytest.approx(4.0 * (1 - math.exp(-1)), rel=0.02)


def test_an_actuator_delay_and_resolution() -> None:
    taus = np.array([[1.04], [2.11], [3.0], [4.0]])
    applied = _actuate(Actuators(delay_steps=2, torque_resolution_Nm=0.1), taus, 1, 1e-4)[:, 0]
    np.testing.assert_allclose(applied, [0.0, 0.0, 1.0, 2.1], atol=1e-12)
    s = _run("paper-levant-1khz", "actuators.delay_steps=1")
    np.testing.assert_array_equal(s["tau_applied_Nm"][1:], s["tau_Nm"][:-1])
    assert np.all(s["tau_applied_Nm"][0] == 0.0)


def test_a_lagging_motor_in_a_run_follows_its_commands() -> None:
    s = _run("paper-levant-1khz", "actuators.bandwidth_hz=200")
    err = s["tau_applied_Nm"] - s["tau_Nm"]
    assert 0 < np.sqrt(np.mean(err[100:] ** 2)) < np.sqrt(np.mean(s["tau_Nm"][100:] ** 2))


def test_ideal_instruments_change_nothing() -> None:
    s = _run()
    np.testing.assert_array_equal(s["q_meas_rad"], s["q_rad"])
    np.testing.assert_array_equal(s["force_meas_N"], s["force_N"])
    np.testing.assert_array_equal(s["tau_applied_Nm"], s["tau_Nm"])
