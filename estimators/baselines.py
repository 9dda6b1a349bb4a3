"""Baseline velocity estimators that make the comparison honest.

- ``finite-difference``: the backward difference (q_j - q_{j-1}) / tau.
- ``dirty-derivative``: s w / (s + w), the band-limited derivative, by Tustin's rule.
- ``truth``: MuJoCo's own joint velocity, contact force and normal (reference runs).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mjforce.estimator import Estimate, Estimator, EstimatorContext, Measurement
from mjforce.params import positive_number


@dataclass(frozen=True)
class FiniteDifferenceConfig:
    """No parameters: the step is the control period."""


class FiniteDifference(Estimator):
    """qdot_j = (q_j - q_{j-1}) / tau; zero at the first sample."""

    Config = FiniteDifferenceConfig

    def reset(self) -> None:
        self._q_prev: np.ndarray | None = None

    def __init__(self, config: FiniteDifferenceConfig, context: EstimatorContext) -> None:
        super().__init__(config, context)
        self.reset()

    def update(self, m: Measurement) -> Estimate:
        q = np.asarray(m.q, dtype=float)
        v = np.zeros_like(q) if self._q_prev is None else (q - self._q_prev) / self.context.dt
        self._q_prev = q.copy()
        return Estimate(qdot=v)


@dataclass(frozen=True)
class DirtyDerivativeConfig:
    """Attributes:
    cutoff_hz: the filter's cut-off frequency w / (2 pi), Hz; below Nyquist.
    """

    cutoff_hz: float = 50.0

    def __post_init__(self) -> None:
        positive_number("cutoff_hz", self.cutoff_hz)


class DirtyDerivative(Estimator):
    """Band-limited derivative s w / (s + w), by Tustin's (bilinear) rule:
    v_j = ((2 - w tau) v_{j-1} + 2 w (q_j - q_{j-1})) / (2 + w tau)."""

    Config = DirtyDerivativeConfig

    def __init__(self, config: DirtyDerivativeConfig, context: EstimatorContext) -> None:
        super().__init__(config, context)
        nyquist = 0.5 / context.dt
        if config.cutoff_hz >= nyquist:
            raise ValueError(f"cutoff_hz must be below the Nyquist rate {nyquist:g} Hz")
        w, tau = 2 * math.pi * config.cutoff_hz, context.dt
        self._a = (2 - w * tau) / (2 + w * tau)
        self._b = 2 * w / (2 + w * tau)
        self.reset()

    def reset(self) -> None:
        self._q_prev: np.ndarray | None = None
        self._v = np.zeros(self.context.n)

    def update(self, m: Measurement) -> Estimate:
        q = np.asarray(m.q, dtype=float)
        if self._q_prev is not None:
            self._v = self._a * self._v + self._b * (q - self._q_prev)
        self._q_prev = q.copy()
        return Estimate(qdot=self._v.copy())


@dataclass(frozen=True)
class TruthConfig:
    """No parameters."""


class Truth(Estimator):
    """Passes MuJoCo's ground truth through: the ideal sensor, for reference runs."""

    Config = TruthConfig
    uses_truth = True
    estimates_force = True
    estimates_normal = True

    def __init__(self, config: TruthConfig, context: EstimatorContext) -> None:
        super().__init__(config, context)

    def reset(self) -> None:
        pass

    def update(self, m: Measurement) -> Estimate:
        if m.truth is None:
            raise RuntimeError("the truth estimator was given no ground truth")
        return Estimate(qdot=m.truth.qdot.copy(), force_N=m.truth.force_N, normal=m.truth.normal.copy())
