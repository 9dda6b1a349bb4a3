"""Realistic actuators: what stands between the controller's torque and MuJoCo's.

The defaults are ideal: the commanded torque is applied unchanged.

Applied torque, per joint: the torque computed at t_k is applied from t_(k+d) (zero before
the first one arrives), quantized to the resolution, saturated at the limit, then lags
behind that target as a first-order system of bandwidth f_a, integrated exactly at the
physics step h:  tau_applied <- b tau_applied + (1 - b) target,  b = exp(-2 pi f_a h),
MuJoCo receiving the value at the start of each physics step.

The estimator's "last torque" is the torque the controller commanded: a real robot knows
what it sent, not what the motor made of it. Where the delay is a known design value
(``known_delay_steps``, the scenario's ``actuators.known_delay_steps``), the estimators (and the
observer) are told of it: their "last torque" is the one commanded that many control periods
before, the one the motor is applying if the delay is as known (another value than
``delay_steps`` is a delay model error).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mjforce.compiled import signals as S
from mjforce.compiled.kernel import jit, matrix, part
from mjforce.instruments.sensors import quantize


@dataclass(frozen=True)
class Actuators:
    """The joint motors (SI). Attributes: torque_limit_Nm per joint (inf: none),
    torque_resolution_Nm (0: none), bandwidth_hz (0: the torque is applied at once),
    delay_steps (control periods between a torque's computation and its application),
    known_delay_steps (the delay the estimators are told of, control periods: the module's
    docstring)."""

    torque_limit_Nm: tuple[float, ...] = (math.inf,)
    torque_resolution_Nm: float = 0.0
    bandwidth_hz: float = 0.0
    delay_steps: int = 0
    known_delay_steps: int = 0

    @property
    def ideal(self) -> bool:
        """The commanded torque applied unchanged, and told to the estimators as it is."""
        return (
            all(math.isinf(x) for x in self.torque_limit_Nm)
            and self.torque_resolution_Nm == 0
            and self.bandwidth_hz == 0
            and self.delay_steps == 0
            and self.known_delay_steps == 0
        )

    @property
    def ring(self) -> int:
        """The commanded torques kept: the last one and those of the longer delay."""
        return max(self.delay_steps, self.known_delay_steps) + 1

    def params(self, n: int, physics_dt: float) -> np.ndarray:
        """[resolution, b, delay, known delay, limit per joint (n)]."""
        b = math.exp(-2 * math.pi * self.bandwidth_hz * physics_dt) if self.bandwidth_hz > 0 else 0.0
        limit = np.broadcast_to(np.asarray(self.torque_limit_Nm, dtype=float), (n,))
        return np.concatenate([[self.torque_resolution_Nm, b, self.delay_steps, self.known_delay_steps], limit])

    def state(self, n: int) -> np.ndarray:
        """[steps so far, the applied torque (n), the target (n), ring buffer ``ring`` x n]."""
        return np.zeros(1 + 2 * n + self.ring * n)


@jit
def command(bus: np.ndarray, L: np.ndarray, params: np.ndarray, state: np.ndarray) -> None:
    """TAU (computed now) -> the target the motor follows from now on: the torque computed
    delay steps ago (zero before the first), quantized, saturated; and the estimators' last
    torque (TAU_PREV): the one computed known-delay steps ago."""
    n = L[S.N_JOINTS]
    res, d, known = params[0], int(params[2]), int(params[3])
    limit = params[4 : 4 + n]
    size = max(d, known) + 1
    k = int(state[0])
    target = state[1 + n : 1 + 2 * n]
    ring = matrix(state[1 + 2 * n : 1 + 2 * n + size * n], size, n)
    tau, prev = part(bus, L, S.TAU, n), part(bus, L, S.TAU_PREV, n)
    ring[k % size, :] = tau
    for j in range(n):
        # computed d (known) steps ago: a slot not written yet (zero) before the first
        v = quantize(ring[(k - d) % size, j], res)
        target[j] = min(max(v, -limit[j]), limit[j])
        prev[j] = ring[(k - known) % size, j]
    state[0] = k + 1


@jit
def apply(bus: np.ndarray, L: np.ndarray, params: np.ndarray, state: np.ndarray, ctrl: np.ndarray, first: bool) -> None:
    """The torque MuJoCo gets for the next physics step: the target at once (no bandwidth) or
    the lag's value, then the lag one physics step on. The first physics step of a control
    period is recorded as TAU_APPLIED."""
    n = L[S.N_JOINTS]
    b = params[1]
    applied, target = state[1 : 1 + n], state[1 + n : 1 + 2 * n]
    out = part(bus, L, S.TAU_APPLIED, n)
    for j in range(n):
        if b == 0.0:
            applied[j] = target[j]
        ctrl[j] = applied[j]
        if first:
            out[j] = applied[j]
        if b != 0.0:
            applied[j] = b * applied[j] + (1.0 - b) * target[j]
