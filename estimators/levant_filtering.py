"""Levant's filtering differentiator (Levant 2019; Levant and Livne 2020), explicit in time.

Differentiation order n_d (outputs z_0 .. z_{n_d} ~ f, f', ..., f^(n_d)) and filtering order
n_f >= 0 (auxiliary states w_1 .. w_{n_f}); n = n_d + n_f. Per joint, with f(t) the measured
position and the homogeneous power [x]^g = |x|^g sign(x):

    w_1'     = -lambda_n L^{1/(n+1)}           [w_1]^{n/(n+1)}         + w_2
    ...
    w_{n_f}' = -lambda_{n_d+1} L^{n_f/(n+1)}   [w_1]^{(n_d+1)/(n+1)}   + z_0 - f
    z_0'     = -lambda_{n_d} L^{(n_f+1)/(n+1)} [w_1]^{n_d/(n+1)}       + z_1
    ...
    z_{n_d-1}' = -lambda_1 L^{n/(n+1)}         [w_1]^{1/(n+1)}         + z_{n_d}
    z_{n_d}'   = -lambda_0 L sign(w_1)

Every equation is driven by one error, w_1, the n_f-fold integral of z_0 - f: that
integration is what filters. With n_f = 0 the error is z_0 - f and this is the standard
differentiator in its non-recursive form (the recursive one is ``levant``). Written for the
stacked state x = (w_1 .. w_{n_f}, z_0 .. z_{n_d}) of size n + 1, with e = x_0 (minus f when
n_f = 0):

    x_i' = -c_i [e]^{a_i} + x_{i+1} - [i = n_f - 1] f,   c_i = lambda_{n-i} L^{(i+1)/(n+1)},
                                                        a_i = (n - i) / (n + 1),   i < n
    x_n' = -c_n sign(e).

The gains lambda_0 .. lambda_n are the non-recursive differentiator's of order n (the filtering
differentiator of total order n uses them unchanged): ``NONRECURSIVE``, n = 1 .. 7. When
|f^(n_d+1)| <= L and the noise is bounded (or, with n_f >= 1, small in the mean), z_i -> f^(i)
in finite time; a noise of amplitude eps that is zero-mean at high frequency is attenuated by the
n_f integrations instead of passing as eps^{(n_d+1-i)/(n_d+1)} (Levant and Livne 2020, Thm. 1).

Discrete time, step tau, as Levant and Livne's discrete version: the w's by Euler, the z's
with the Taylor terms sum_{s=2}^{n_d - i} tau^s / s! z_{i+s} of the proper discretisation
(Livne and Levant 2014), which keep the accuracy orders O(L tau^{n_d+1-i}) without noise.
Like ``levant``, the estimate at t_j is built from the samples before t_j (``sample =
"previous"``), or predicted over the step with the linear part (the sample f(t_j) its input) and
then corrected with the error at the prediction (``sample = "current"``, as ``levant-implicit``
and a Kalman filter use f(t_j)). The sample enters at w_{n_f} and reaches the error w_1 through
the w's Euler steps: a jump of f moves z_1 n_f + 1 steps later with the previous sample, at once
(n_f <= 1) or n_f - 1 steps later with the current one (tests/test_information.py). The first
sample sets z_0 = f, every other state 0.
``levant-implicit`` (levant_implicit.py) is the implicit Euler discretisation of the same
equations.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mjforce.estimators.levant import check_sample
from mjforce.plugins import Estimate, Estimator, EstimatorContext, Kernel, Measurement, jit, part, per_joint, positive
from mjforce.plugins import signals as S

#: the non-recursive differentiator's gains lambda_0 .. lambda_n for n = 1 .. 7 (Levant and Livne
#: 2020, Table 1; the same values as Levant 2018's "Sliding mode differentiation" tables)
NONRECURSIVE = {
    1: (1.1, 1.5),
    2: (1.1, 2.12, 2.0),
    3: (1.1, 3.06, 4.16, 3.0),
    4: (1.1, 4.57, 9.30, 10.03, 5.0),
    5: (1.1, 6.75, 20.26, 32.24, 23.72, 7.0),
    6: (1.1, 9.91, 43.65, 101.96, 110.08, 47.69, 10.0),
    7: (1.1, 14.13, 88.78, 295.74, 455.40, 281.37, 84.14, 12.0),
}


@dataclass(frozen=True)
class FilteringConfig:
    """Parameters of the filtering differentiator.

    Attributes:
        order: n_d >= 1, the differentiation order (outputs z_0 .. z_{n_d}).
        filtering_order: n_f >= 0 (0: the standard differentiator, non-recursive form).
            order + filtering_order <= 7 with the built-in gains.
        lipschitz: L, a bound on |f^(n_d+1)| (rad/s^(n_d+1)), one number or one per joint.
        gains: explicit lambda_0 .. lambda_n (n = order + filtering_order), or None for
            ``NONRECURSIVE[n]``.
        sample: "previous" (the estimate at t_j from the samples before t_j) or "current"
            (predicted over the step, then corrected with the sample at t_j).
    """

    order: int = 3
    filtering_order: int = 2
    lipschitz: float | tuple[float, ...] = 1.0
    gains: tuple[float, ...] | None = None
    sample: str = "previous"

    def __post_init__(self) -> None:
        for key, low in (("order", 1), ("filtering_order", 0)):
            v = getattr(self, key)
            if isinstance(v, bool) or not isinstance(v, int) or v < low:
                raise ValueError(f"{key} must be a whole number >= {low}, got {v!r}")
        positive("lipschitz", self.lipschitz)
        n = self.order + self.filtering_order
        if self.gains is None:
            if n not in NONRECURSIVE:
                raise ValueError(
                    f"order + filtering_order = {n}: the built-in gains go to 7; give gains (lambda_0..lambda_{n})"
                )
        else:
            positive("gains", self.gains)
            if len(self.gains) != n + 1:
                raise ValueError(f"gains: n = {n} needs {n + 1} values lambda_0..lambda_n, got {len(self.gains)}")
        check_sample(self.sample)

    @property
    def lambdas(self) -> tuple[float, ...]:
        n = self.order + self.filtering_order
        return tuple(float(x) for x in (self.gains if self.gains is not None else NONRECURSIVE[n]))


def _explicit_joint_py(x: np.ndarray, p: np.ndarray, j: int, f: float, started: float) -> None:
    """One joint, in place on x = (w_1 .. w_{n_f}, z_0 .. z_{n_d}, the previous sample): advance
    with the previous sample, then keep f as the next step's; or (the current sample) predict
    with f as the input and correct at the prediction."""
    n, nf, tau, nj = int(p[0]), int(p[1]), p[2], int(p[3])
    m = n + 1
    c, at = p[4 + j * m : 4 + (j + 1) * m], 4 + nj * m
    a, taylor = p[at : at + m], p[at + m : at + m + m * m]
    current = p[at + m + m * m] != 0.0
    if started == 0.0:  # the first sample: z_0 = f, the rest 0
        for i in range(m):
            x[i] = 0.0
        x[nf] = f
    elif current:
        new = np.zeros(m)
        for i in range(m):  # the linear part over the step, the sample taken now as its input
            s = 0.0
            for col in range(i + 2, m):
                s += taylor[i * m + col] * x[col]
            linear = x[i + 1] if i < n else 0.0
            if i == nf - 1:
                linear -= f
            new[i] = x[i] + tau * linear + s
        e = new[0] - f if nf == 0 else new[0]  # the error at the prediction
        for i in range(n):
            new[i] -= tau * c[i] * math.copysign(abs(e) ** a[i], e)
        new[n] -= tau * c[n] * (1.0 if e > 0 else (-1.0 if e < 0 else 0.0))
        for i in range(m):
            x[i] = new[i]
    else:
        prev = x[m]
        e = x[0] - prev if nf == 0 else x[0]
        xdot = np.zeros(m)
        for i in range(n):
            xdot[i] = x[i + 1] - c[i] * math.copysign(abs(e) ** a[i], e)
            if i == nf - 1:
                xdot[i] -= prev
        xdot[n] = -c[n] * (1.0 if e > 0 else (-1.0 if e < 0 else 0.0))
        new = np.zeros(m)
        for i in range(m):
            s = 0.0
            for col in range(i + 2, m):
                s += taylor[i * m + col] * x[col]
            new[i] = x[i] + tau * xdot[i] + s
        for i in range(m):
            x[i] = new[i]
    x[m] = f


_explicit_joint = jit(_explicit_joint_py)


@jit
def _filtering_step(bus: np.ndarray, L: np.ndarray, params: np.ndarray, state: np.ndarray) -> None:
    """``LevantFiltering.update``: each joint's explicit step, output z_1."""
    nj = L[S.N_JOINTS]
    n, nf = int(params[0]), int(params[1])
    q, out = part(bus, L, S.Q_MEAS, nj), part(bus, L, S.QDOT_HAT, nj)
    started = state[nj * (n + 2)]
    for j in range(nj):
        at = j * (n + 2)
        _explicit_joint(state[at : at + n + 2], params, j, q[j], started)
        out[j] = state[at + nf + 1]
    state[nj * (n + 2)] = 1.0
    bus[L[S.F_HAT]] = np.nan
    part(bus, L, S.NORMAL_HAT, L[S.DIM])[:] = np.nan


class LevantFiltering(Estimator):
    """Model-free velocity from joint positions, robust to noise that is small in the mean."""

    Config = FilteringConfig
    #: the per-joint step (uncompiled, for update()) and its compiled kernel
    _joint = staticmethod(_explicit_joint_py)
    _step = staticmethod(_filtering_step)

    @property
    def sample(self) -> str:
        return self.config.sample

    def __init__(self, config: FilteringConfig, context: EstimatorContext) -> None:
        super().__init__(config, context)
        self.nf, self.nd = config.filtering_order, config.order
        self.n = n = self.nf + self.nd
        lam = config.lambdas
        L = per_joint("lipschitz", config.lipschitz, context.n)
        self._c = np.array([[lam[n - i] * Lj ** ((i + 1) / (n + 1)) for i in range(n + 1)] for Lj in L])
        self._a = np.array([(n - i) / (n + 1) for i in range(n + 1)])
        self._p = self._params()  # fixed for the run: built once, read by update() and the kernel
        self.reset()

    def _params(self) -> np.ndarray:
        """[n, n_f, tau, joints, c (joints x (n+1)), a (n+1), taylor ((n+1) x (n+1)), 1 for the
        current sample]: the kernel's params."""
        n, nf, tau = self.n, self.nf, self.context.dt
        taylor = np.zeros((n + 1, n + 1))
        for i in range(nf, n + 1):  # the z's only: z_i gets tau^s/s! z_{i+s}, s = 2 .. n_d - i
            for s in range(2, n - i + 1):
                taylor[i, i + s] = tau**s / math.factorial(s)
        current = float(self.config.sample == "current")
        return np.concatenate([[n, nf, tau, self.context.n], self._c.ravel(), self._a, taylor.ravel(), [current]])

    def reset(self) -> None:
        # per joint: x (n + 1), the previous sample; then [started]
        self._state = np.zeros(self.context.n * (self.n + 2) + 1)

    def update(self, m: Measurement) -> Estimate:
        q = np.asarray(m.q, dtype=float)
        n, nj = self.n, self.context.n
        started = self._state[-1]
        joint = type(self)._joint  # the Python reference: the same code as the kernel's, not compiled
        for j in range(nj):
            joint(self._state[j * (n + 2) : (j + 1) * (n + 2)], self._p, j, float(q[j]), started)
        self._state[-1] = 1.0
        z = np.stack([self._state[j * (n + 2) + self.nf : j * (n + 2) + n + 1] for j in range(nj)])
        return Estimate(qdot=z[:, 1].copy(), derivatives=z.T.copy())

    def kernel(self) -> Kernel:
        return Kernel(type(self)._step, self._p.copy(), np.zeros_like(self._state))
