"""Realistic sensors: what stands between MuJoCo's truth and the estimator.

The defaults are ideal: today's measurements and torques pass unchanged.

Measured joint positions, per joint, each control step t_k:
    quantized to the encoder grid  q_j = round(q / Delta) Delta,  Delta = 2 pi / counts
    (the grid starts at q = 0 rad); plus noise (uniform in [-b, b] or gaussian of sigma b);
    then delayed: the estimator gets at t_k what was measured at t_(k-d).
Measured contact force, each control step:
    first-order low-pass  y_k = a y_(k-1) + (1 - a) f_k,  a = exp(-2 pi f_c tau),
    the exact discretisation at the control period tau of y' = 2 pi f_c (f - y) with the
    force held over the period before the sample (y_0 = f_0: the sensor starts settled);
    plus bias, plus noise, saturated to [-range, range], quantized to the resolution;
    then delayed like the positions.
Before a delayed signal's first sample arrives, the estimator gets the first measurement.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mjforce.compiled import signals as S
from mjforce.compiled.kernel import jit, matrix, part

NOISES = ("uniform", "gaussian")


@dataclass(frozen=True)
class Sensors:
    """The measurements (SI). 0 means ideal for counts, bandwidths, resolutions and delays.

    Attributes:
        force_sensor: the robot has a contact-force sensor.
        encoder_counts_per_rev: counts per revolution, per joint (0: exact positions).
        noise: "uniform" (the noise keys are bounds) or "gaussian" (they are sigmas).
        position_noise_rad, force_noise_N: the noise's bound or sigma.
        force_bias_N: added to the force.
        force_bandwidth_hz: the force sensor's first-order low-pass (0: none).
        force_range_N: the force saturates at +-range (inf: none).
        force_resolution_N: the force is quantized to this step (0: none).
        position_delay_steps, force_delay_steps: control periods between a measurement and the
            estimator.
    """

    force_sensor: bool = True
    encoder_counts_per_rev: tuple[float, ...] = (0.0,)
    noise: str = "uniform"
    position_noise_rad: float = 0.0
    force_noise_N: float = 0.0
    force_bias_N: float = 0.0
    force_bandwidth_hz: float = 0.0
    force_range_N: float = math.inf
    force_resolution_N: float = 0.0
    position_delay_steps: int = 0
    force_delay_steps: int = 0

    def position_std_rad(self, n: int) -> tuple[float, ...]:
        """Each joint's measured-position error as a standard deviation, rad: the encoder's
        quantisation (Delta^2 / 12, Delta = 2 pi / counts) and the noise (b^2 / 3 uniform in
        [-b, b], b^2 gaussian), independent; delays are not counted."""
        counts = np.broadcast_to(np.asarray(self.encoder_counts_per_rev, dtype=float), (n,))
        b = self.position_noise_rad
        noise = b * b / 3.0 if self.noise == "uniform" else b * b
        return tuple(math.sqrt((2 * math.pi / c) ** 2 / 12.0 + noise if c > 0 else noise) for c in counts.tolist())

    def params(self, n: int, dt: float) -> np.ndarray:
        """[gaussian, position noise, force noise, sensor, bias, a, range, resolution,
        position delay, force delay, grid step per joint (n; 0: exact)]."""
        counts = np.broadcast_to(np.asarray(self.encoder_counts_per_rev, dtype=float), (n,))
        grid = np.where(counts > 0, 2 * math.pi / np.where(counts > 0, counts, 1.0), 0.0)
        a = math.exp(-2 * math.pi * self.force_bandwidth_hz * dt) if self.force_bandwidth_hz > 0 else 0.0
        head = [
            float(self.noise == "gaussian"),
            self.position_noise_rad,
            self.force_noise_N,
            float(self.force_sensor),
            self.force_bias_N,
            a,
            self.force_range_N,
            self.force_resolution_N,
            self.position_delay_steps,
            self.force_delay_steps,
        ]
        return np.concatenate([head, grid])

    def state(self, n: int) -> np.ndarray:
        """[started, filtered force, then the ring buffers: positions (dq + 1) x n, forces df + 1]."""
        return np.zeros(2 + (self.position_delay_steps + 1) * n + self.force_delay_steps + 1)


@jit
def quantize(x: float, step: float) -> float:
    return x if step <= 0.0 else math.floor(x / step + 0.5) * step  # to the nearest grid point


@jit
def measure(
    bus: np.ndarray,
    L: np.ndarray,
    params: np.ndarray,
    state: np.ndarray,
    noise: np.ndarray,
    i: int,
    q_in: np.ndarray,
    f_in: float,
) -> None:
    """The angles the encoders see q_in (the truth's Q, or an elastic joint's motor angles:
    ``mjforce.world.elastic``) and the force the sensor sees f_in (the truth's F, or a
    wrist sensor's compensated reading: ``mjforce.instruments.wrist``) -> Q_MEAS and F_MEAS,
    through the models above. noise[i] = [u_1..u_n, u_f, ...]: uniform in [-1, 1], or standard normal."""
    n = L[S.N_JOINTS]
    b_q, b_f, sensor = params[1], params[2], params[3]
    bias, a, f_range, f_res = params[4], params[5], params[6], params[7]
    dq, df = int(params[8]), int(params[9])
    grid = params[10 : 10 + n]
    ring_q = matrix(state[2 : 2 + (dq + 1) * n], dq + 1, n)
    ring_f = state[2 + (dq + 1) * n : 3 + (dq + 1) * n + df]
    k = int(state[0])  # steps measured so far
    slot = k % (dq + 1)
    for j in range(n):
        v = q_in[j]
        if grid[j] > 0.0:
            v = quantize(v, grid[j])
        if b_q != 0.0:
            v += b_q * noise[i, j]
        ring_q[slot, j] = v
        if k == 0:  # before the first delayed sample arrives: the first measurement
            for s in range(dq + 1):
                ring_q[s, j] = v
    out = part(bus, L, S.Q_MEAS, n)
    old = (k + 1) % (dq + 1)  # the slot of the sample measured dq steps ago (or of the first)
    for j in range(n):
        out[j] = ring_q[old, j]
    if sensor == 0.0:
        bus[L[S.F_MEAS]] = np.nan
    else:
        f = f_in
        y = f if (k == 0 or a == 0.0) else a * state[1] + (1.0 - a) * f
        state[1] = y
        v = y + bias
        if b_f != 0.0:
            v += b_f * noise[i, n]
        v = min(max(v, -f_range), f_range)
        v = quantize(v, f_res)
        slot_f = k % (df + 1)
        ring_f[slot_f] = v
        if k == 0:
            ring_f[:] = v
        bus[L[S.F_MEAS]] = ring_f[(k + 1) % (df + 1)]
    state[0] = k + 1
