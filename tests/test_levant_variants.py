"""Issue 22 (part): Levant's filtering differentiator and the implicit discretisation, against
their theory (accuracy orders, noise filtering, the implicit step's exactness) and in the
paper's scheme."""

from __future__ import annotations

import math

import numpy as np
import pytest
from helpers import assert_same, both_paths

import mjforce
from mjforce.estimators.levant_filtering import NONRECURSIVE, FilteringConfig, LevantFiltering
from mjforce.estimators.levant_implicit import ImplicitConfig, LevantImplicit, root_py
from mjforce.plugins import EstimatorContext, Measurement


class _Channels:
    """A stand-in for Dynamics: the differentiators need only the number of channels."""

    n = 1


def _make(implicit: bool, tau: float, **params) -> LevantFiltering:
    cls, cfg = (LevantImplicit, ImplicitConfig) if implicit else (LevantFiltering, FilteringConfig)
    return cls(cfg(**params), EstimatorContext(_Channels(), tau))


def _velocity_error(est: LevantFiltering, tau: float, T: float, noise: float = 0.0, last: float = 3.0):
    """RMS and max of |z_1 - cos t| over the last ``last`` seconds, f = sin t (+ uniform noise)."""
    rng = np.random.default_rng(5)
    steps = round(T / tau)
    eta = rng.uniform(-noise, noise, steps)
    errs = []
    zero = np.zeros(1)
    for j in range(steps):
        t = j * tau
        e = est.update(Measurement(t, np.array([math.sin(t) + eta[j]]), zero))
        if t >= T - last:
            errs.append(e.qdot[0] - math.cos(t))
    errs = np.abs(errs)
    return float(np.sqrt(np.mean(errs**2))), float(errs.max())


@pytest.mark.parametrize(
    ("implicit", "params", "order"),
    [
        (False, {"order": 2, "filtering_order": 0}, 2),
        (False, {"order": 3, "filtering_order": 0}, 3),
        (False, {"order": 2, "filtering_order": 2}, 2),
        (True, {"order": 2}, 1),
        (True, {"order": 3}, 1),
        (True, {"order": 2, "filtering_order": 2}, 1),
    ],
)
def test_the_velocity_error_falls_at_the_discretisations_order(implicit: bool, params: dict, order: int) -> None:
    """Without noise, halving tau divides z_1's error by 2^(n_d) with the proper explicit
    discretisation (O(L tau^{n_d+1-i})); implicit Euler is first order (z_1 lags by tau f''/2)."""
    errors = [_velocity_error(_make(implicit, tau, lipschitz=2.0, **params), tau, T=20.0)[1] for tau in (4e-3, 2e-3)]
    slope = math.log2(errors[0] / errors[1])
    assert abs(slope - order) < 0.3, (errors, slope)


@pytest.mark.slow
def test_filtering_rejects_sampled_noise_that_the_standard_differentiator_passes() -> None:
    """Uniform sample noise of 1e-4 rad: the standard differentiator's error is set by the noise
    (eps^{n_d/(n_d+1)}) and does not fall when sampling 10x faster; the filtering one's n_f = 2
    integrations average the noise out, so its error falls with tau (Levant and Livne 2020)."""
    err = {}
    for nf in (0, 2):
        for tau in (1e-3, 1e-4):
            est = _make(False, tau, order=2, filtering_order=nf, lipschitz=2.0)
            err[nf, tau] = _velocity_error(est, tau, T=10.0, noise=1e-4)[0]
    assert 0.8 < err[0, 1e-4] / err[0, 1e-3] < 1.25, err
    assert err[2, 1e-4] < 0.6 * err[2, 1e-3], err
    assert err[2, 1e-4] < 0.5 * err[0, 1e-4], err


def test_the_implicit_step_cancels_the_error_and_does_not_chatter() -> None:
    """After a position step the explicit differentiator keeps chattering at the sampling
    scale; the implicit one settles to the exact derivatives of a constant (and of a ramp) to
    rounding: inside the sign's band its new error is cancelled and the map is deadbeat."""
    tau = 1e-3
    for implicit, quiet in ((True, True), (False, False)):
        est = _make(implicit, tau, order=3, filtering_order=0, lipschitz=50.0)
        v = []
        for j in range(6000):
            e = est.update(Measurement(j * tau, np.array([0.0 if j < 100 else 0.01]), np.zeros(1)))
            v.append(e.qdot[0])
        tail = np.abs(v[-1000:]).max()
        assert (tail < 1e-12) if quiet else (tail > 1e-7), (implicit, tail)
    est = _make(True, tau, order=3, lipschitz=50.0)
    for j in range(8000):
        e = est.update(Measurement(j * tau, np.array([0.3 + 0.02 * j * tau]), np.zeros(1)))
    assert abs(e.qdot[0] - 0.02) < 1e-12 and abs(e.derivatives[0][0] - (0.3 + 0.02 * 7999 * tau)) < 1e-12


def test_the_implicit_root_solves_its_polynomial() -> None:
    """u^{n+1} + A_0 u^n + ... + A_n = |p| by Newton from above, on coefficients spanning the
    scales of tau = 1e-5 .. 1e-2 and L = 1 .. 1e6."""
    rng = np.random.default_rng(0)
    for _ in range(300):
        n = int(rng.integers(1, 8))
        tau, L = 10 ** rng.uniform(-5, -2), 10 ** rng.uniform(0, 6)
        lam = NONRECURSIVE[n]
        A = np.array([tau ** (m + 1) * lam[n - m] * L ** ((m + 1) / (n + 1)) for m in range(n + 1)])
        target = A[n] * 10 ** rng.uniform(0.01, 12)
        u = root_py(A, target)
        P = sum(a * u ** (n - m) for m, a in enumerate(A)) + u ** (n + 1)
        assert u > 0 and P == pytest.approx(target, rel=1e-12)


def test_bad_parameters_get_keyed_messages() -> None:
    with pytest.raises(ValueError, match="order must be a whole number >= 1"):
        FilteringConfig(order=0)
    with pytest.raises(ValueError, match="filtering_order must be a whole number >= 0"):
        FilteringConfig(filtering_order=-1)
    with pytest.raises(ValueError, match="built-in gains go to 7"):
        FilteringConfig(order=5, filtering_order=3)
    with pytest.raises(ValueError, match="needs 4 values"):
        FilteringConfig(order=2, filtering_order=1, gains=(1.1, 2.0))
    assert ImplicitConfig().filtering_order == 0 and FilteringConfig().filtering_order == 2
    assert FilteringConfig(order=5, filtering_order=3, gains=(1.0,) * 9).lambdas == (1.0,) * 9


@pytest.mark.parametrize(
    "estimator",
    [
        "estimator.params={order = 3, filtering_order = 2, lipschitz = 5.0}",
        "estimator.params={order = 3, lipschitz = 1e5}",
    ],
    ids=["levant-filtering", "levant-implicit"],
)
def test_each_runs_the_same_on_both_paths(estimator: str, request: pytest.FixtureRequest) -> None:
    """realistic-levant's conditions (encoders, noise, delays), each variant for the velocity."""
    name = request.node.callspec.id
    a, b = both_paths("realistic-levant", [f'estimator.name="{name}"', estimator, "simulation.duration_s=0.3"])
    assert a.status == "ok"
    assert_same(a, b)


def test_the_implicit_differentiator_breaks_paper_levant_1khz_s_limit_cycle() -> None:
    """Issue 22's case to beat: at 1 kHz the explicit differentiator needs a small L (L = 1:
    a stick-slip limit cycle, velocity error 0.062 rad/s) and diverges at L = 1e5, its
    discretisation chattering entering the torque through Kv. The implicit one at L = 1e5
    (no chattering) keeps contact, meets the targets and estimates to < 0.01 rad/s RMS."""
    m = mjforce.run("paper-levant-1khz", set={"estimator.name": "levant-implicit",
                                              "estimator.params": {"order": 3, "lipschitz": 1e5}}).metrics  # fmt: skip
    assert m["status"] == "ok" and m["meets_targets"] and m["contact_lost_s"] == 0.0
    assert m["rms_velocity_error_rad_s"] < 0.01
    explicit = mjforce.run("paper-levant-1khz", set={"estimator.params.lipschitz": 1e5, "simulation.duration_s": 3.0})
    assert explicit.metrics["status"] == "diverged"
