"""A linear Kalman filter per joint: the practitioner's velocity estimator (model-free).

Each joint's position is modelled as the output of a chain of integrators
driven by white noise of spectral density q (Bar-Shalom, Li and Kirubarajan,
"Estimation with Applications to Tracking and Navigation", 2001, sec. 6.2-6.3):

- ``white-acceleration`` (a continuous white-noise acceleration model), state
  x = [q, q'], q in rad^2/s^3;
- ``white-jerk`` (continuous white-noise jerk), state x = [q, q', q''], q in
  rad^2/s^5 (the default: a path whose acceleration changes smoothly, as the
  minimum-jerk plans here do).

Sampled exactly at the control period tau, x_{j+1} = F x_j + w_j with
F = exp(A tau) (F_ab = tau^(b-a) / (b-a)! for b >= a) and the process noise's
covariance Q_d = q * integral_0^tau exp(A s) B B^T exp(A s)^T ds, whose
entries are Q_ab = q tau^(2m-1-a-b) / ((m-1-a)! (m-1-b)! (2m-1-a-b)) for a
state of size m. The measurement is the encoder's position, z_j = q_j + v_j,
v_j of variance R: the sensors' quantisation Delta^2 / 12 and noise (b^2 / 3
uniform, b^2 gaussian), as the context gives them (``position_std_rad``), or
the ``position_std_rad`` parameter.

Each control step (the first sample only initialises x = [z, 0, ...]):

    predict   x- = F x,            P- = F P F^T + Q_d
    update    S = P-_00 + R,       K = P-_{:,0} / S
              x = x- + K (z - x-_0),   P = P- - K K^T S

With ``steady_state``, K is the gain of the discrete algebraic Riccati
equation's solution (scipy), from the first step on: the filter the time-
varying one converges to (tests/test_kalman.py holds both against the DARE).
The estimate is x_1, the velocity; ``derivatives`` holds x.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mjforce.plugins import (
    Estimate,
    Estimator,
    EstimatorContext,
    Kernel,
    Measurement,
    flag,
    jit,
    matrix,
    one_of,
    part,
    per_joint,
    positive,
)
from mjforce.plugins import signals as S

MODELS = {"white-acceleration": 2, "white-jerk": 3}  #: the model's name -> the state's size m
#: the first sample's prior spread on the velocity (rad/s) and the acceleration (rad/s^2):
#: wide against the plans here (at most ~0.1 rad/s), so the first steps follow the data
INITIAL_STD = (1.0, 10.0)


@dataclass(frozen=True)
class KalmanConfig:
    """Parameters of the Kalman filter.

    Attributes:
        model: "white-jerk" (state q, q', q'') or "white-acceleration" (q, q').
        spectral_density: q, the white noise's spectral density, rad^2/s^5 (jerk) or
            rad^2/s^3 (acceleration); one number or one per joint. Larger: faster, noisier.
        position_std_rad: the measurement's standard deviation, rad, one number or one per
            joint; unset: from the scenario's sensors (quantisation and noise). Must be > 0
            for ``steady_state``.
        steady_state: use the Riccati equation's steady-state gain from the first step.
    """

    model: str = "white-jerk"
    spectral_density: float | tuple[float, ...] = 1e3
    position_std_rad: float | tuple[float, ...] | None = None
    steady_state: bool = False

    def __post_init__(self) -> None:
        one_of("model", self.model, sorted(MODELS))
        positive("spectral_density", self.spectral_density)
        if self.position_std_rad is not None:
            std = np.atleast_1d(np.asarray(self.position_std_rad, dtype=float))
            if not (np.all(np.isfinite(std)) and np.all(std >= 0)):
                raise ValueError(f"position_std_rad must be finite and >= 0, got {self.position_std_rad!r}")
        flag("steady_state", self.steady_state)


def transition(m: int, tau: float) -> np.ndarray:
    """F = exp(A tau) of a chain of m integrators: F_ab = tau^(b-a) / (b-a)!."""
    return np.array([[tau ** (b - a) / math.factorial(b - a) if b >= a else 0.0 for b in range(m)] for a in range(m)])


def process_noise(m: int, tau: float, q: float) -> np.ndarray:
    """Q_d of white noise of spectral density q driving the last of m integrators, over tau."""
    k = 2 * m - 1
    f = math.factorial
    rows = [[q * tau ** (k - a - b) / (f(m - 1 - a) * f(m - 1 - b) * (k - a - b)) for b in range(m)] for a in range(m)]
    return np.array(rows)


def steady_state_prior(F: np.ndarray, Q: np.ndarray, R: float) -> np.ndarray:
    """The a-priori covariance P- the filter converges to (the discrete Riccati equation)."""
    from scipy.linalg import solve_discrete_are

    H = np.zeros((1, len(F)))
    H[0, 0] = 1.0
    return solve_discrete_are(F.T, H.T, Q, np.array([[R]]))


class KalmanFilter(Estimator):
    """Velocity from joint positions by a Kalman filter per joint (no H, C or g)."""

    Config = KalmanConfig

    def __init__(self, config: KalmanConfig, context: EstimatorContext) -> None:
        super().__init__(config, context)
        n, tau = context.n, context.dt
        m = MODELS[config.model]
        self.m = m
        std = config.position_std_rad if config.position_std_rad is not None else context.position_std_rad
        R = per_joint("position_std_rad", std if std else 0.0, n) ** 2
        q = per_joint("spectral_density", config.spectral_density, n)
        self._F = transition(m, tau)
        self._Q = np.stack([process_noise(m, tau, qj) for qj in q])
        self._R = R
        self._K = np.zeros((n, m))
        if config.steady_state:
            if not np.all(R > 0):
                raise ValueError(
                    "steady_state needs a measurement noise: set position_std_rad > 0 (the scenario's sensors are "
                    "exact)"
                )
            for j in range(n):
                P = steady_state_prior(self._F, self._Q[j], float(R[j]))
                self._K[j] = P[:, 0] / (P[0, 0] + R[j])
        self._p = self._params()  # fixed for the run: built once, read by update() and the kernel
        self.reset()

    def reset(self) -> None:
        n, m = self.context.n, self.m
        self._x = np.zeros((n, m))
        self._P = np.zeros((n, m, m))
        self._started = 0.0

    def _params(self) -> np.ndarray:
        """[m, steady, F (m m), then per joint: Q (m m), R, K (m)] (the kernel's params)."""
        per = [np.concatenate([self._Q[j].ravel(), [self._R[j]], self._K[j]]) for j in range(self.context.n)]
        head = [float(self.m), float(self.config.steady_state)]
        return np.concatenate([head, self._F.ravel(), *per])

    def update(self, m: Measurement) -> Estimate:
        z = np.asarray(m.q, dtype=float)
        for j in range(self.context.n):  # the Python reference: the same code as the kernel's, not compiled
            _kalman_joint_py(self._x[j], self._P[j], self._p, j, float(z[j]), self._started)
        self._started = 1.0
        return Estimate(qdot=self._x[:, 1].copy(), derivatives=self._x.T.copy())

    def kernel(self) -> Kernel:
        # state per joint: x (m), P (m m); then [started]
        n, m = self.context.n, self.m
        return Kernel(_kalman_step, self._p.copy(), np.zeros(n * (m + m * m) + 1))


def _kalman_joint_py(x: np.ndarray, P: np.ndarray, params: np.ndarray, j: int, z: float, started: float) -> None:
    """One joint's step (the equations above), in place on x and P; the same code compiled."""
    m = int(params[0])
    F = params[2 : 2 + m * m]
    base = 2 + m * m + j * (m * m + 1 + m)
    Q, R, K = params[base : base + m * m], params[base + m * m], params[base + m * m + 1 : base + m * m + 1 + m]
    if started == 0.0:  # the first sample: the position measured, the rest wide open
        for a in range(m):
            x[a] = z if a == 0 else 0.0
            for b in range(m):
                P[a, b] = 0.0
        P[0, 0] = R
        for a in range(1, m):
            P[a, a] = INITIAL_STD[a - 1] ** 2
        return
    # predict: x- = F x, P- = F P F^T + Q (F is upper triangular)
    xp = np.zeros(m)
    for a in range(m):
        s = 0.0
        for b in range(a, m):
            s += F[a * m + b] * x[b]
        xp[a] = s
    FP = np.zeros((m, m))
    for a in range(m):
        for b in range(m):
            s = 0.0
            for c in range(a, m):
                s += F[a * m + c] * P[c, b]
            FP[a, b] = s
    Pp = np.zeros((m, m))
    for a in range(m):
        for b in range(m):
            s = 0.0
            for c in range(b, m):
                s += FP[a, c] * F[b * m + c]
            Pp[a, b] = s + Q[a * m + b]
    # update with the measured position
    S_ = Pp[0, 0] + R
    gain = np.zeros(m)
    for a in range(m):
        gain[a] = K[a] if params[1] != 0.0 else Pp[a, 0] / S_
    e = z - xp[0]
    for a in range(m):
        x[a] = xp[a] + gain[a] * e
    for a in range(m):
        for b in range(m):
            if params[1] != 0.0:  # the steady-state gain: P = (I - K H) P- (I - K H)^T + K R K^T
                P[a, b] = Pp[a, b] - gain[a] * Pp[0, b] - Pp[a, 0] * gain[b] + gain[a] * gain[b] * S_
            else:
                P[a, b] = Pp[a, b] - gain[a] * gain[b] * S_


_kalman_joint = jit(_kalman_joint_py)


@jit
def _kalman_step(bus: np.ndarray, L: np.ndarray, params: np.ndarray, state: np.ndarray) -> None:
    n = L[S.N_JOINTS]
    m = int(params[0])
    q, v = part(bus, L, S.Q_MEAS, n), part(bus, L, S.QDOT_HAT, n)
    started = state[n * (m + m * m)]
    for j in range(n):
        at = j * (m + m * m)
        x = state[at : at + m]
        P = matrix(state[at + m : at + m + m * m], m, m)
        _kalman_joint(x, P, params, j, q[j], started)
        v[j] = x[1]
    state[n * (m + m * m)] = 1.0
    bus[L[S.F_HAT]] = np.nan
    part(bus, L, S.NORMAL_HAT, L[S.DIM])[:] = np.nan
