"""Baseline velocity estimators that make the comparison honest.

- ``finite-difference``: the backward difference (q_j - q_{j-1}) / tau.
- ``dirty-derivative``: s w / (s + w), the band-limited derivative, by Tustin's rule.
- ``truth``: MuJoCo's own joint velocity, contact force and normal (reference runs).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mjforce.plugins import Estimate, Estimator, EstimatorContext, Kernel, Measurement, jit, part, positive_number
from mjforce.plugins import signals as S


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

    def kernel(self) -> Kernel:
        # state: [started, q_prev (n)]; params: [dt]
        return Kernel(_finite_difference_step, np.array([self.context.dt]), np.zeros(1 + self.context.n))


@jit
def _finite_difference_step(bus: np.ndarray, L: np.ndarray, params: np.ndarray, state: np.ndarray) -> None:
    n = L[S.N_JOINTS]
    q, v = part(bus, L, S.Q_MEAS, n), part(bus, L, S.QDOT_HAT, n)
    q_prev = state[1 : 1 + n]
    for i in range(n):
        v[i] = (q[i] - q_prev[i]) / params[0] if state[0] else 0.0
        q_prev[i] = q[i]
    state[0] = 1.0
    bus[L[S.F_HAT]] = np.nan
    part(bus, L, S.NORMAL_HAT, L[S.DIM])[:] = np.nan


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

    def kernel(self) -> Kernel:
        # state: [started, q_prev (n), v (n)]; params: [a, b]
        return Kernel(_dirty_derivative_step, np.array([self._a, self._b]), np.zeros(1 + 2 * self.context.n))


@jit
def _dirty_derivative_step(bus: np.ndarray, L: np.ndarray, params: np.ndarray, state: np.ndarray) -> None:
    n = L[S.N_JOINTS]
    q, out = part(bus, L, S.Q_MEAS, n), part(bus, L, S.QDOT_HAT, n)
    q_prev, v = state[1 : 1 + n], state[1 + n : 1 + 2 * n]
    for i in range(n):
        if state[0]:
            v[i] = params[0] * v[i] + params[1] * (q[i] - q_prev[i])
        q_prev[i] = q[i]
        out[i] = v[i]
    state[0] = 1.0
    bus[L[S.F_HAT]] = np.nan
    part(bus, L, S.NORMAL_HAT, L[S.DIM])[:] = np.nan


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
        vector = m.truth.force_N * m.truth.normal  # the true normal force, along the true normal
        return Estimate(qdot=m.truth.qdot.copy(), force_N=m.truth.force_N, normal=m.truth.normal.copy(),
                        force_vector=vector)  # fmt: skip

    def kernel(self) -> Kernel:
        return Kernel(_truth_step, np.zeros(0), np.zeros(0))


@jit
def _truth_step(bus: np.ndarray, L: np.ndarray, params: np.ndarray, state: np.ndarray) -> None:
    n, d = L[S.N_JOINTS], L[S.DIM]
    part(bus, L, S.QDOT_HAT, n)[:] = part(bus, L, S.QDOT, n)
    bus[L[S.F_HAT]] = bus[L[S.F]]
    part(bus, L, S.NORMAL_HAT, d)[:] = part(bus, L, S.NORMAL, d)
    vector, normal = part(bus, L, S.F_HAT_VEC, d), part(bus, L, S.NORMAL, d)
    for a in range(d):
        vector[a] = bus[L[S.F]] * normal[a]
