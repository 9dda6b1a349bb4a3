"""Issue 22 (part): the Kalman filter per joint, against its theory (the exact sampled model,
the Riccati equation's steady state) and in the paper's scheme on both paths."""

from __future__ import annotations

import math

import numpy as np
import pytest
from helpers import assert_same, both_paths
from scipy.linalg import expm

from mjforce.errors import InputError
from mjforce.estimators.kalman import (
    MODELS,
    KalmanConfig,
    KalmanFilter,
    process_noise,
    steady_state_prior,
    transition,
)
from mjforce.instruments.sensors import Sensors
from mjforce.plugins import EstimatorContext, Measurement
from mjforce.scenario.build import build
from mjforce.scenario.scenario import load

TAU = 1e-3


@pytest.mark.parametrize("m", sorted(MODELS.values()))
def test_the_sampled_model_is_van_loans(m: int) -> None:
    """F and Q_d against Van Loan's matrix exponential of [[-A, B q B^T], [0, A^T]] tau."""
    q = 37.0
    A = np.diag(np.ones(m - 1), 1)
    B = np.zeros((m, 1))
    B[-1, 0] = 1.0
    M = np.block([[-A, q * B @ B.T], [np.zeros((m, m)), A.T]]) * TAU
    E = expm(M)
    F = E[m:, m:].T
    Qd = F @ E[:m, m:]
    assert np.allclose(transition(m, TAU), F, rtol=1e-12, atol=1e-15)
    assert np.allclose(process_noise(m, TAU, q), Qd, rtol=1e-9, atol=1e-22)


def _filter(paper, **params) -> KalmanFilter:
    return KalmanFilter(KalmanConfig(**params), EstimatorContext(paper.dynamics, TAU, 2))


@pytest.mark.parametrize("model", sorted(MODELS))
def test_the_time_varying_filter_converges_to_the_riccati_steady_state(paper, model: str) -> None:
    """P and K of the time-varying filter after 20 s reach the discrete algebraic Riccati
    equation's solution, which the steady-state option uses from the first step."""
    std, q = 1e-5, 100.0
    kf = _filter(paper, model=model, spectral_density=q, position_std_rad=std)
    rng = np.random.default_rng(3)
    for k in range(20_000):
        kf.update(Measurement(k * TAU, rng.normal(0.0, std, 2), np.zeros(2)))
    m = MODELS[model]
    prior = steady_state_prior(transition(m, TAU), process_noise(m, TAU, q), std**2)
    gain = prior[:, 0] / (prior[0, 0] + std**2)
    posterior = prior - np.outer(gain, gain) * (prior[0, 0] + std**2)
    for j in range(2):
        np.testing.assert_allclose(kf._P[j], posterior, rtol=1e-6)
    steady = _filter(paper, model=model, spectral_density=q, position_std_rad=std, steady_state=True)
    np.testing.assert_allclose(steady._K[0], gain, rtol=1e-12)


def test_it_tracks_a_quadratic_path_exactly_and_agrees_with_its_steady_state(paper) -> None:
    """A path of constant acceleration is the white-jerk model without noise: the velocity
    estimate converges to the truth; with noisy samples the two gains give the same estimate
    once the time-varying one has settled."""
    kf = _filter(paper, spectral_density=1.0, position_std_rad=1e-9)
    a, v0 = np.array([0.3, -0.2]), np.array([0.05, 0.1])
    for k in range(3000):
        t = k * TAU
        est = kf.update(Measurement(t, v0 * t + 0.5 * a * t * t, np.zeros(2)))
    np.testing.assert_allclose(est.qdot, v0 + a * 2.999, rtol=0, atol=1e-7)
    np.testing.assert_allclose(est.derivatives[2], a, rtol=0, atol=1e-4)
    rng = np.random.default_rng(1)
    tv, ss = (_filter(paper, spectral_density=100.0, position_std_rad=1e-5, steady_state=s) for s in (False, True))
    for k in range(6000):
        z = 0.01 * math.sin(k * TAU) + rng.normal(0.0, 1e-5, 2)
        e_tv, e_ss = tv.update(Measurement(k * TAU, z, np.zeros(2))), ss.update(Measurement(k * TAU, z, np.zeros(2)))
    np.testing.assert_allclose(e_tv.qdot, e_ss.qdot, rtol=0, atol=1e-9)


def test_the_measurement_noise_comes_from_the_sensors() -> None:
    """R from the scenario's encoders (Delta^2 / 12) and noise; steady_state with exact
    positions is refused with a keyed one-line error."""
    assert Sensors(encoder_counts_per_rev=(2**17,)).position_std_rad(2) == pytest.approx(
        (2 * math.pi / 2**17 / math.sqrt(12),) * 2, rel=1e-12
    )
    assert Sensors(noise="gaussian", position_noise_rad=2e-4).position_std_rad(1) == pytest.approx((2e-4,))
    assert Sensors(noise="uniform", position_noise_rad=3e-4).position_std_rad(1) == pytest.approx(
        (3e-4 / math.sqrt(3),)
    )
    sim = build(load("realistic-levant", ["estimator.name=kalman", "estimator.params={}"]))
    assert sim.estimator._R == pytest.approx([(2 * math.pi / 2**17) ** 2 / 12] * 2, rel=1e-12)
    with pytest.raises(InputError, match=r"estimator\.params\.steady_state: steady_state needs a measurement noise"):
        build(load("paper-levant-1khz", ["estimator.name=kalman", "estimator.params={steady_state = true}"]))
    with pytest.raises(ValueError, match="model must be one of"):
        KalmanConfig(model="white-snap")


@pytest.mark.parametrize("overrides", [[], ["estimator.params={steady_state = true, spectral_density = 100.0}"]])
def test_the_kalman_scheme_runs_the_same_on_both_paths(overrides: list[str]) -> None:
    """realistic-levant's conditions (encoders, noise, delays), the Kalman filter for the velocity."""
    a, b = both_paths("realistic-levant", ["estimator.name=kalman", "estimator.params={}",
                                           "simulation.duration_s=0.3", *overrides])  # fmt: skip
    assert a.status == "ok"
    assert_same(a, b)
