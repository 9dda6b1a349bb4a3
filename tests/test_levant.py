"""Issue 3: the Levant differentiator's accuracy orders (Levant 2003; Livne & Levant 2014)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from mjforce.estimators.levant import LevantConfig, LevantDifferentiator
from mjforce.plugins.estimator import EstimatorContext, Measurement


@dataclass
class _Channels:
    """A stand-in for Dynamics: the differentiator needs only the number of channels."""

    n: int


def _worst_errors(k: int, tau: float, noise: np.ndarray, disc: str = "proper", T: float = 20.0):
    """Max |z_i - f^(i)| over [T/2, T] for f = sin t (|f^(k+1)| <= 1, L = 2), per channel."""
    n = noise.size
    est = LevantDifferentiator(
        LevantConfig(order=k, lipschitz=2.0, discretization=disc),
        EstimatorContext(_Channels(n), tau),
    )
    steps = round(T / tau)
    rng = np.random.default_rng(7)
    eta = rng.uniform(-1.0, 1.0, (steps, n)) * noise
    worst = np.zeros((k + 1, n))
    zero = np.zeros(n)
    for j in range(steps):
        t = j * tau
        z = est.update(Measurement(t, np.sin(t) + eta[j], zero)).derivatives
        if t >= T / 2:
            truth = np.sin(t + np.arange(k + 1) * np.pi / 2)
            worst = np.maximum(worst, np.abs(z - truth[:, None]))
    return worst


@pytest.mark.parametrize("k", [1, 2, 3, 4, 5])
def test_sampling_error_falls_at_the_homogeneous_rate(k: int) -> None:
    """Proper discretisation: halving tau divides z_i's error by 2^(k+1-i)."""
    e1 = _worst_errors(k, 0.01, np.zeros(1))[:, 0]
    e2 = _worst_errors(k, 0.005, np.zeros(1))[:, 0]
    slopes = np.log2(e1 / e2)
    expected = k + 1 - np.arange(k + 1)
    assert np.all(np.abs(slopes - expected) < 0.25), (slopes, expected)


def test_euler_loses_the_higher_orders() -> None:
    """Explicit Euler keeps z_0's order but z_1's error falls only like tau (k = 3):
    the reason the proper discretisation exists."""
    e1 = _worst_errors(3, 0.01, np.zeros(1), "euler")[:, 0]
    e2 = _worst_errors(3, 0.005, np.zeros(1), "euler")[:, 0]
    slopes = np.log2(e1 / e2)
    assert abs(slopes[0] - 4) < 0.25
    assert abs(slopes[1] - 1) < 0.25


@pytest.mark.slow
@pytest.mark.parametrize("k", [1, 2, 3, 4, 5])
def test_noise_error_scales_like_eps_to_the_homogeneous_power(k: int) -> None:
    """Bounded noise of size eps: z_i's error ~ eps^((k+1-i)/(k+1)). Two channels, eps = 1e-3
    and 1e-5, at a step small enough that the sampling error is negligible."""
    w = _worst_errors(k, 1e-4, np.array([1e-3, 1e-5]), T=10.0)
    exponents = np.log(w[:, 0] / w[:, 1]) / np.log(100.0)
    expected = (k + 1 - np.arange(k + 1)) / (k + 1)
    assert np.all(np.abs(exponents - expected) < 0.15), (exponents, expected)


def test_first_sample_initialises_without_a_peak() -> None:
    est = LevantDifferentiator(LevantConfig(order=3), EstimatorContext(_Channels(2), 1e-3))
    q0 = np.array([1.2, -0.4])
    first = est.update(Measurement(0.0, q0, np.zeros(2)))
    assert np.array_equal(first.derivatives[0], q0)
    assert np.all(first.derivatives[1:] == 0)
    # a constant signal stays exactly constant: no spurious transient
    for j in range(1, 100):
        e = est.update(Measurement(j * 1e-3, q0, np.zeros(2)))
    assert np.array_equal(e.derivatives[0], q0) and np.all(e.qdot == 0)
    est.reset()
    again = est.update(Measurement(0.0, -q0, np.zeros(2)))
    assert np.array_equal(again.derivatives[0], -q0)


def test_gain_sets() -> None:
    assert LevantConfig(order=5).lambdas[:6] == (1.1, 1.5, 2.0, 3.0, 5.0, 8.0)
    assert LevantConfig(order=7, gains="newer").lambdas == (
        1.1,
        1.5,
        2.0,
        3.0,
        5.0,
        7.0,
        10.0,
        12.0,
    )
    assert LevantConfig(order=2, gains=(1.0, 2.0, 3.0)).lambdas == (1.0, 2.0, 3.0)
    with pytest.raises(ValueError, match="gains"):
        LevantConfig(order=6)  # the 2003 set stops at k = 5
