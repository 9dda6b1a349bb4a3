"""Issue 3: the estimator interface, the registry, the baselines and parameter checks."""

from __future__ import annotations

import numpy as np
import pytest

from mjforce.estimators.baselines import DirtyDerivativeConfig
from mjforce.estimators.gpi import GPIConfig, GPIObserver
from mjforce.estimators.levant import LevantConfig, LevantDifferentiator
from mjforce.plugins import registry
from mjforce.plugins.estimator import Estimate, Estimator, EstimatorContext, GroundTruth, Measurement
from mjforce.plugins.params import build_config
from mjforce.world.model import Robot

BUILT_IN = ["dirty-derivative", "finite-difference", "gpi", "levant", "truth"]


def test_all_built_ins_are_registered_by_name() -> None:
    assert set(BUILT_IN) <= set(registry.names(registry.ESTIMATORS))
    for name in BUILT_IN:
        cls = registry.load(registry.ESTIMATORS, name)
        assert issubclass(cls, Estimator)


def test_unknown_name_lists_the_installed_ones() -> None:
    with pytest.raises(ValueError, match=r"unknown estimator .luenberger.; installed: .*gpi.*levant"):
        registry.load(registry.ESTIMATORS, "luenberger")


def _ramp(est: Estimator, slope: np.ndarray, steps: int = 400, dt: float = 1e-3) -> Estimate:
    truth = GroundTruth(qdot=slope, force_N=12.5, normal=np.array([0.0, 1.0]), in_contact=True)
    q0 = np.array([0.3, -0.2])
    for j in range(steps):
        e = est.update(Measurement(j * dt, q0 + slope * j * dt, np.zeros(2), truth=truth))
    return e


# the GPI observer needs the torque that produced the motion: it is tested in test_gpi.py
@pytest.mark.parametrize("name", ["dirty-derivative", "finite-difference", "levant", "truth"])
def test_every_model_free_estimator_follows_a_ramp_and_resets(name: str, paper: Robot) -> None:
    cls = registry.load(registry.ESTIMATORS, name)
    ctx = EstimatorContext(paper.dynamics, 1e-3)
    est = cls(cls.Config(), ctx)
    slope = np.array([0.5, -0.25])
    e = _ramp(est, slope, steps=3000)
    assert e.qdot.shape == (2,)
    assert np.allclose(e.qdot, slope, atol=1e-6)
    est.reset()
    first = est.update(Measurement(0.0, np.zeros(2), np.zeros(2), truth=GroundTruth(slope, 0.0, np.ones(2), False)))
    if name == "truth":
        assert np.array_equal(first.qdot, slope)
    else:
        assert np.all(first.qdot == 0)  # no history after reset


def test_truth_passes_force_and_normal_and_needs_truth(paper: Robot) -> None:
    cls = registry.load(registry.ESTIMATORS, "truth")
    est = cls(cls.Config(), EstimatorContext(paper.dynamics, 1e-3))
    assert cls.uses_truth
    e = _ramp(est, np.array([1.0, 2.0]), steps=2)
    assert e.force_N == 12.5 and np.array_equal(e.normal, [0.0, 1.0])
    with pytest.raises(RuntimeError, match="no ground truth"):
        est.update(Measurement(0.0, np.zeros(2), np.zeros(2)))


@pytest.mark.parametrize(
    ("cls", "params", "word"),
    [
        (LevantConfig, dict(order=0), "order"),
        (LevantConfig, dict(order=2.5), "order"),
        (LevantConfig, dict(lipschitz=0.0), "lipschitz"),
        (LevantConfig, dict(lipschitz=-3.0), "lipschitz"),
        (LevantConfig, dict(lipschitz=float("nan")), "lipschitz"),
        (LevantConfig, dict(gains="fast"), "gains"),
        (LevantConfig, dict(gains=(1.1, -1.5, 2.0, 3.0)), "gains"),
        (LevantConfig, dict(discretization="rk4"), "discretization"),
        (GPIConfig, dict(p=0), "p"),
        (GPIConfig, dict(Lambda=0.0), "Lambda"),
        (GPIConfig, dict(Lambda=-20.0), "Lambda"),
        (GPIConfig, dict(gains=(1.0, 2.0)), "gains"),
        (GPIConfig, dict(p=1, gains=(1.0, 1.0, 5.0)), "Hurwitz"),
        (GPIConfig, dict(gamma=0.0), "gamma"),
        (GPIConfig, dict(epsilon_N=-1.0), "epsilon_N"),
        (GPIConfig, dict(clutch_time_s=-0.1), "clutch_time_s"),
        (GPIConfig, dict(initial_normal=(0.0, 0.0)), "initial_normal"),
        (GPIConfig, dict(transition_aware=True), "transition_aware needs friction_aware"),
        (DirtyDerivativeConfig, dict(cutoff_hz=0.0), "cutoff_hz"),
    ],
)
def test_bad_parameters_raise_naming_the_parameter(cls: type, params: dict, word: str) -> None:
    with pytest.raises(ValueError, match=word):
        cls(**params)


def test_wrong_vector_length_is_rejected(paper: Robot) -> None:
    ctx = EstimatorContext(paper.dynamics, 1e-3)
    with pytest.raises(ValueError, match="lipschitz must be one number or 2 numbers"):
        LevantDifferentiator(LevantConfig(lipschitz=(1.0, 2.0, 3.0)), ctx)
    with pytest.raises(ValueError, match="Lambda must be one number or 2 numbers"):
        GPIObserver(GPIConfig(Lambda=(20.0, 20.0, 20.0)), ctx)
    with pytest.raises(ValueError, match="initial_normal must have 2 entries"):
        GPIObserver(GPIConfig(initial_normal=(0.0, 0.0, 1.0)), ctx)
    with pytest.raises(ValueError, match="cutoff_hz must be below the Nyquist"):
        registry.load(registry.ESTIMATORS, "dirty-derivative")(DirtyDerivativeConfig(600.0), ctx)


def test_build_config_rejects_unknown_parameters() -> None:
    assert build_config(LevantConfig, {"order": 2}).order == 2
    with pytest.raises(ValueError, match="unknown parameter 'oder'"):
        build_config(LevantConfig, {"oder": 2})
