"""The Levant differentiator of any order k >= 1 (paper eqs. 23-27, corrected; Levant 2003).

Per joint, with f(t) the measured position and v_{-1} = f,

    v_i    = -lambda_{k-i} L^{1/(k+1-i)} |z_i - v_{i-1}|^{(k-i)/(k+1-i)} sign(z_i - v_{i-1})
             + z_{i+1},                                   zdot_i = v_i,   i = 0 .. k-1
    zdot_k = -lambda_0 L sign(z_k - v_{k-1}),

so that z_i -> f^(i) in finite time when |f^(k+1)| <= L. The paper's eq. (24)
prints the exponent (k+1)/k; that is a typo (docs/design.md, "The paper's equations as implemented"): the homogeneous
exponent is (k-i)/(k+1-i).

Discrete time, step tau = the control period, sample f_j = f(t_j):

- ``euler``:  z_i(t_{j+1}) = z_i + tau v_i;
- ``proper`` (Livne & Levant 2014): the same plus the Taylor terms
  sum_{s=2}^{k-i} tau^s / s! z_{i+s}, which keeps the continuous
  differentiator's accuracy, |z_i - f^(i)| = O(L tau^{k+1-i}).

Both are z(t_{j+1}) = T z(t_j) + tau c(z(t_j), f_j): T the linear part over the step (z_i +
tau z_{i+1}, and the Taylor terms), c the correction terms, c_i = v_i - z_{i+1} (and zdot_k).
Which sample the estimate at t_j is made with (``sample``):

- ``previous`` (the default: the standard sampled scheme, and our reading of the paper): the
  estimate at t_j is z(t_j), built from the samples before t_j;
- ``current``: predict over the step, then correct with the sample taken now,
  z(t_j) = T z(t_{j-1}) + tau c(T z(t_{j-1}), f_j), so the estimate at t_j uses f(t_j), as a
  Kalman filter's update, the GPI observer and the implicit differentiator do (one sample
  less lag; the same equations, still explicit).

The first sample initialises z_0 = f(t_0) and z_{i>0} = 0, so the start has no spurious peak.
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
    jit,
    matrix,
    one_of,
    part,
    per_joint,
    positive,
)
from mjforce.plugins import signals as S

#: which sample the estimate at t_j is made with (the module's docstring)
SAMPLES = ("previous", "current")

#: Levant (2003)'s recommended lambda_0 .. lambda_5
LEVANT_2003 = (1.1, 1.5, 2.0, 3.0, 5.0, 8.0)
#: a newer recommended recursive set, lambda_0 .. lambda_7 (docs/design.md, "The paper's equations as implemented")
NEWER = (1.1, 1.5, 2.0, 3.0, 5.0, 7.0, 10.0, 12.0)
GAIN_SETS = {"levant2003": LEVANT_2003, "newer": NEWER}


@dataclass(frozen=True)
class LevantConfig:
    """Parameters of the Levant differentiator.

    Attributes:
        order: k >= 1; outputs z_0 .. z_k. The paper's scheme uses k = 3.
        lipschitz: L, a bound on |f^(k+1)| (rad/s^(k+1)), one number or one per joint.
        gains: "levant2003", "newer", or explicit lambda_0 .. lambda_k.
        discretization: "proper" (Livne-Levant 2014) or "euler".
        sample: "previous" (the estimate at t_j from the samples before t_j) or "current"
            (predicted over the step, then corrected with the sample at t_j).
    """

    order: int = 3
    lipschitz: float | tuple[float, ...] = 50.0
    gains: str | tuple[float, ...] = "levant2003"
    discretization: str = "proper"
    sample: str = "previous"

    def __post_init__(self) -> None:
        if isinstance(self.order, bool) or not isinstance(self.order, int) or self.order < 1:
            raise ValueError(f"order must be a whole number >= 1, got {self.order!r}")
        positive("lipschitz", self.lipschitz)
        if isinstance(self.gains, str):
            if self.gains not in GAIN_SETS:
                raise ValueError(f"gains must be one of {sorted(GAIN_SETS)} or a list, got {self.gains!r}")
        else:
            positive("gains", self.gains)
        if len(self.lambdas) < self.order + 1:
            raise ValueError(
                f"gains: order {self.order} needs {self.order + 1} values lambda_0..lambda_k, "
                f"the set has {len(self.lambdas)}"
            )
        if self.discretization not in ("proper", "euler"):
            raise ValueError(f"discretization must be 'proper' or 'euler', got {self.discretization!r}")
        check_sample(self.sample)

    @property
    def lambdas(self) -> tuple[float, ...]:
        g = GAIN_SETS[self.gains] if isinstance(self.gains, str) else tuple(self.gains)
        return tuple(float(x) for x in g)


def check_sample(sample: object) -> None:
    """Raise ValueError naming the parameter unless it is "previous" or "current"."""
    one_of("sample", sample, SAMPLES)


class LevantDifferentiator(Estimator):
    """Model-free velocity (and higher derivatives) from joint positions alone."""

    Config = LevantConfig

    @property
    def sample(self) -> str:
        return self.config.sample

    def __init__(self, config: LevantConfig, context: EstimatorContext) -> None:
        super().__init__(config, context)
        k, n = config.order, context.n
        self.k = k
        L = per_joint("lipschitz", config.lipschitz, n)
        lam = np.asarray(config.lambdas[: k + 1])
        # c[i] = lambda_{k-i} L^{1/(k+1-i)} and exponent a[i] = (k-i)/(k+1-i), i = 0..k
        # per joint j: c[i] = lambda_{k-i} L_j^{1/(k+1-i)}; exponent a[i] = (k-i)/(k+1-i), i = 0..k
        self._cj = [[float(lam[k - i] * Lj ** (1.0 / (k + 1 - i))) for i in range(k + 1)] for Lj in L]
        self._a = [(k - i) / (k + 1 - i) for i in range(k + 1)]
        tau = context.dt
        # the proper discretisation's Taylor terms: row i holds (i + s, tau^s / s!), s = 2 .. k-i
        proper = config.discretization == "proper"
        self._T_rows = [
            [(i + s, tau**s / math.factorial(s)) for s in range(2, k - i + 1)] if proper else [] for i in range(k + 1)
        ]
        self.reset()

    def reset(self) -> None:
        # one list of floats z_0 .. z_k per joint: for a few channels, plain floats are several
        # times faster than numpy arrays in this inner loop
        self._z = [[0.0] * (self.k + 1) for _ in range(self.context.n)]
        self._f_prev: list[float] | None = None

    def _advance(self, f: list[float]) -> None:
        """z(t_j) -> z(t_{j+1}) with the samples f = f(t_j) of every joint."""
        k, tau, T = self.k, self.context.dt, self._T_rows
        for j, z in enumerate(self._z):
            c, a = self._cj[j], self._a
            zdot = [0.0] * (k + 1)
            prev = f[j]
            for i in range(k):
                e = z[i] - prev
                zdot[i] = z[i + 1] - c[i] * math.copysign(abs(e) ** a[i], e)
                prev = zdot[i]
            e = z[k] - prev
            zdot[k] = -c[k] * ((e > 0) - (e < 0))  # -lambda_0 L sign(e)
            self._z[j] = [z[i] + tau * zdot[i] + sum(coef * z[col] for col, coef in T[i]) for i in range(k + 1)]

    def _predict_correct(self, f: list[float]) -> None:
        """z(t_{j-1}) -> z(t_j) with the samples f = f(t_j): the linear part over the step, then
        the correction terms at the prediction, with the sample taken now (``sample = "current"``)."""
        k, tau, T = self.k, self.context.dt, self._T_rows
        for j, z in enumerate(self._z):
            c, a = self._cj[j], self._a
            zp = [z[i] + (tau * z[i + 1] if i < k else 0.0) + sum(coef * z[col] for col, coef in T[i])
                  for i in range(k + 1)]  # fmt: skip
            corr = [0.0] * (k + 1)
            prev = f[j]
            for i in range(k):
                e = zp[i] - prev
                corr[i] = -c[i] * math.copysign(abs(e) ** a[i], e)
                prev = zp[i + 1] + corr[i]  # v_i
            e = zp[k] - prev
            corr[k] = -c[k] * ((e > 0) - (e < 0))
            self._z[j] = [zp[i] + tau * corr[i] for i in range(k + 1)]

    def update(self, m: Measurement) -> Estimate:
        q = np.asarray(m.q, dtype=float)
        if self._f_prev is None:
            for j, z in enumerate(self._z):
                z[:] = [float(q[j])] + [0.0] * self.k
        elif self.config.sample == "current":
            self._predict_correct(q.tolist())
        else:
            self._advance(self._f_prev)
        self._f_prev = q.tolist()
        derivatives = np.array(self._z).T
        return Estimate(qdot=derivatives[1].copy(), derivatives=derivatives)

    def kernel(self) -> Kernel:
        """params: [k, tau, c (n x (k+1)), a (k+1), taylor (k+1) x (k+1): tau^s / s! at [i, i+s] for
        the proper discretisation's terms, 1 for the current sample]; state: [started, f_prev (n),
        z (n x (k+1)), scratch (2 (k+1))]."""
        k, n = self.k, self.context.n
        taylor = np.zeros((k + 1, k + 1))
        for i, row in enumerate(self._T_rows):
            for col, coef in row:
                taylor[i, col] = coef
        current = float(self.config.sample == "current")
        params = np.concatenate([[k, self.context.dt], np.ravel(self._cj), self._a, taylor.ravel(), [current]])
        return Kernel(_levant_step, params, np.zeros(1 + n + (n + 2) * (k + 1)))


@jit
def _levant_step(bus: np.ndarray, L: np.ndarray, params: np.ndarray, state: np.ndarray) -> None:
    """``LevantDifferentiator.update`` (eqs. 23-27): advance z with the previous sample (or
    predict it and correct with the current one), output z_1."""
    n, k = L[S.N_JOINTS], int(params[0])
    tau, m = params[1], k + 1
    c = matrix(params[2 : 2 + n * m], n, m)
    a = params[2 + n * m : 2 + n * m + m]
    taylor = matrix(params[2 + n * m + m : 2 + n * m + m + m * m], m, m)
    current = params[2 + n * m + m + m * m] != 0.0
    q, out = part(bus, L, S.Q_MEAS, n), part(bus, L, S.QDOT_HAT, n)
    f_prev, z = state[1 : 1 + n], matrix(state[1 + n : 1 + n + n * m], n, m)
    zdot, znew = state[1 + n + n * m : 1 + n + (n + 1) * m], state[1 + n + (n + 1) * m : 1 + n + (n + 2) * m]
    for j in range(n):
        if state[0] and current:  # the prediction into znew, the corrections into zdot
            for i in range(m):
                s = 0.0
                for col in range(i + 2, m):
                    s += taylor[i, col] * z[j, col]
                znew[i] = z[j, i] + (tau * z[j, i + 1] if i < k else 0.0) + s
            prev = q[j]
            for i in range(k):
                e = znew[i] - prev
                zdot[i] = -c[j, i] * math.copysign(abs(e) ** a[i], e)
                prev = znew[i + 1] + zdot[i]
            e = znew[k] - prev
            zdot[k] = -c[j, k] * ((e > 0) - (e < 0))
            for i in range(m):
                z[j, i] = znew[i] + tau * zdot[i]
        elif state[0]:
            prev = f_prev[j]
            for i in range(k):
                e = z[j, i] - prev
                zdot[i] = z[j, i + 1] - c[j, i] * math.copysign(abs(e) ** a[i], e)
                prev = zdot[i]
            e = z[j, k] - prev
            zdot[k] = -c[j, k] * ((e > 0) - (e < 0))
            for i in range(m):
                s = 0.0
                for col in range(i + 2, m):
                    s += taylor[i, col] * z[j, col]
                znew[i] = z[j, i] + tau * zdot[i] + s
            z[j, :] = znew
        else:
            z[j, 0] = q[j]
            z[j, 1:] = 0.0
        f_prev[j] = q[j]
        out[j] = z[j, 1]
    state[0] = 1.0
    bus[L[S.F_HAT]] = np.nan
    part(bus, L, S.NORMAL_HAT, L[S.DIM])[:] = np.nan
