"""Issue 22 (part): the generalised-momentum observer, and schemes composed of two estimators
(the velocity from one, the force and normal from the scenario's [observer])."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import assert_same, both_paths

import mjforce
from mjforce.errors import InputError
from mjforce.estimators.momentum import MomentumConfig

TRUTH_AND_MOMENTUM = {"estimator.name": "truth", "estimator.params": {}, "observer.name": "momentum"}


def _lowpass(f: np.ndarray, K: float, dt: float) -> np.ndarray:
    """The residual's theory, rdot = K (tau_ext - r), through the observer's own discretisation:
    y_k = (y_{k-1} + K dt f_{k-1}) / (1 + K dt), y_0 = 0."""
    y = np.zeros_like(f)
    for k in range(1, len(f)):
        y[k] = (y[k - 1] + K * dt * f[k - 1]) / (1 + K * dt)
    return y


@pytest.mark.parametrize("gain", [20.0, 100.0])
def test_the_force_estimate_is_the_true_force_through_a_first_order_lag(gain: float) -> None:
    """With the true velocity and the true model the residual is the external torque through
    a first-order low-pass of bandwidth K: the observer's force follows the true force so
    filtered (its rise from 0 at t = 0 included: about 1 - 1/e at t = 1/K) to a small fraction
    of a N."""
    r = mjforce.run("paper-levant-1khz", set={**TRUTH_AND_MOMENTUM, "observer.params": {"gain": gain},
                                              "simulation.duration_s": 3.0})  # fmt: skip
    s = r.series
    t, f, fo = s["t_s"], s["force_N"], s["force_obs_N"]
    lagged = _lowpass(f, gain, t[1] - t[0])
    assert np.sqrt(np.mean((fo - lagged) ** 2)) < 0.15
    i = np.searchsorted(t, 1.0 / gain)  # the lag is there: at t = 1/K the estimate has not risen yet
    assert 0.4 < fo[i] / f[i] < 0.75
    m = r.metrics
    assert m["rms_observer_normal_error_deg"] < 1.0 and m["rms_observer_force_error_N"] < (0.5 if gain < 50 else 0.15)
    assert m["rms_force_estimate_error_N"] is None  # the truth estimator estimates no force


def test_a_levant_scheme_without_a_force_sensor() -> None:
    """The issue's composition: the implicit Levant differentiator's velocity, the momentum
    observer's force (no force sensor), the known surface, on paper-levant-1khz's task: contact
    kept and the targets met on the fast path, the force estimate close to the truth."""
    scheme = {
        "estimator.name": "levant-implicit",
        "estimator.params": {"order": 3, "lipschitz": 1e5},
        "observer.name": "momentum",
        "sensors.force_sensor": False,
        "controller.force_source": "observer",
    }
    r = mjforce.run("paper-levant-1khz", set=scheme)
    m = r.metrics
    assert m["status"] == "ok" and m["meets_targets"] and m["contact_lost_s"] == 0.0 and m["loop"] == "fast"
    assert m["observer"] == "momentum" and m["rms_observer_force_error_N"] < 0.5
    assert np.all(np.isnan(r.series["force_meas_N"]))  # no sensor: the force came from the observer


@pytest.mark.parametrize(
    ("scenario", "sets"),
    [
        ("realistic-levant", {"estimator.name": "kalman", "observer.name": "momentum", "sensors.force_sensor": False,
                              "controller.force_source": "observer", "controller.normal_source": "observer"}),
        ("realistic-levant", {"estimator.name": "levant-implicit", "estimator.params": {"lipschitz": 1e5},
                              "observer.name": "momentum", "observer.params": {"friction": False}}),
        ("ur5-sphere-levant", {"estimator.name": "levant-implicit", "estimator.params": {"lipschitz": 1e5},
                               "observer.name": "momentum", "sensors.force_sensor": False,
                               "controller.force_source": "observer", "simulation.duration_s": 0.05}),
    ],
    ids=["kalman+momentum, its force and normal", "levant-implicit+momentum, logged only", "the UR5 (least squares)"],
)  # fmt: skip
def test_compositions_run_the_same_on_both_paths(scenario: str, sets: dict) -> None:
    """realistic-levant's conditions, and the UR5 on its sphere: the Python path (the plugins'
    update()) and the fast path (the kernels, fused) give the same series."""
    a, b = both_paths(scenario, {"estimator.params": {}, "simulation.duration_s": 0.3, **sets})
    assert a.status == "ok"
    assert np.isfinite(a.series["force_obs_N"][1:]).all() and np.isfinite(a.series["normal_obs"][1:]).all()
    assert_same(a, b)


@pytest.mark.parametrize(
    ("sets", "message"),
    [
        ({"estimator.name": "momentum"}, "estimator.name: 'momentum' needs a velocity from another estimator"),
        ({"controller.force_source": "observer"}, 'controller.force_source: "observer" needs an [observer]'),
        ({"observer.name": "levant", "controller.force_source": "observer"},
         "controller.force_source: the observer 'levant' does not estimate the force"),
        ({"estimator.name": "gpi", "observer.name": "momentum"},
         "'momentum' and the estimator 'gpi' both need the model term"),
        ({"observer.name": "momentum", "observer.params": {"gain": -1.0}}, "observer.params.gain"),
        ({"observer.name": "momentum", "observer.paramz": {}}, "observer.paramz: unknown key"),
    ],
)  # fmt: skip
def test_bad_compositions_get_one_keyed_line(sets: dict, message: str) -> None:
    sets = {"estimator.params": {}, **sets}
    with pytest.raises(InputError, match=r"^paper-levant-1khz: --set: ") as e:
        mjforce.check(["paper-levant-1khz"], set=sets)
    assert message in str(e.value) and "\n" not in str(e.value), str(e.value)


def test_existing_schemes_have_no_observer() -> None:
    """Every built-in runs as before: no observer, its series NaN, no observer rows."""
    r = mjforce.run("paper-levant-1khz", set={"simulation.duration_s": 0.2})
    assert r.metrics["observer"] is None and r.metrics["rms_observer_force_error_N"] is None
    assert np.all(np.isnan(r.series["force_obs_N"])) and np.all(np.isnan(r.series["normal_obs"]))


def test_config_errors() -> None:
    with pytest.raises(ValueError, match="initial_normal must not be zero"):
        MomentumConfig(initial_normal=(0.0, 0.0))
    with pytest.raises(ValueError, match="gain"):
        MomentumConfig(gain=0.0)
