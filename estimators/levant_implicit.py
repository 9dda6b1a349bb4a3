"""The implicit (chattering-free) discretisation of the Levant differentiator, with a filtering order.

The continuous equations are ``levant-filtering``'s (levant_filtering.py): the stacked state
x = (w_1 .. w_{n_f}, z_0 .. z_{n_d}), n = n_d + n_f, every equation driven by one error e.
Implicit Euler (Brogliato, Polyakov and Efimov 2020; the arbitrary-order scheme of Mojallizadeh,
Brogliato and Acary 2021) evaluates the right-hand side, the sign's multivalued graph Sgn
included, at the new state, with the current sample f = f(t_{j+1}):

    x_n^+ = x_n - tau c_n psi_n,
    x_i^+ = x_i + tau (x_{i+1}^+ - c_i psi_i - [i = n_f - 1] f),    i = n-1 .. 0,

with psi_i = [e^+]^{a_i} and psi_n in Sgn(e^+). Unrolled, the new error solves one scalar
inclusion,

    e^+ + sum_{m=0}^{n} A_m psi_m(e^+)  =  p,   A_m = tau^{m+1} c_m,
    p = sum_{m=0}^{n} tau^m x_m - tau^{n_f} f        (the error the explicit step would predict),

whose left side is strictly increasing in e^+, so it has one solution:

- |p| <= A_n: e^+ = 0 and psi_n = p / A_n in [-1, 1]. The error is cancelled within the step
  and the sign takes the value that does it, instead of chattering between +-1: on a constant
  or a ramp the estimate settles to the exact derivatives, to rounding (the explicit schemes
  keep chattering at O(L tau^{n+1-i})).
- otherwise e^+ = sign(p) u^{n+1}, where u > 0 is the root of the polynomial (the homogeneous
  powers [e]^{(n-m)/(n+1)} become u^{n-m})

      P(u) = u^{n+1} + A_0 u^n + A_1 u^{n-1} + ... + A_{n-1} u + A_n = |p|,

  increasing and convex on u >= 0: Newton's method from an upper bound (each term alone
  reaching |p|) decreases monotonically to it.

Then the back-substitution above gives x^+. The price of implicit Euler is its order: the
linear part's (I - tau A)^-1 makes z_1 lag by tau f''/2 (first order in tau, against the
proper explicit scheme's O(L tau^{n_d})); on the paper's path at 1 kHz at most ~5e-5 rad/s.
I tried keeping the linear part exact (exp(A tau), the Taylor terms) with the implicit
corrections: for n_d >= 3 its map inside the sign's band has eigenvalues of modulus 1.19, so
the error leaves the band again and chatters; plain implicit Euler's map there is nilpotent
(deadbeat), which is why it settles. The estimate at t_j uses the sample f(t_j) (the implicit
step needs it): one sample fresher than the explicit schemes', built from the samples before
t_j. The first sample sets z_0 = f, every other state 0.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mjforce.estimators.levant_filtering import FilteringConfig, LevantFiltering
from mjforce.plugins import jit, part
from mjforce.plugins import signals as S

#: Newton's iterations at most (from the upper bound it converges in well under 20)
NEWTON_STEPS = 60


@dataclass(frozen=True)
class ImplicitConfig(FilteringConfig):
    """Parameters of the implicit differentiator: ``levant-filtering``'s, with the filtering
    order 0 by default (the standard differentiator, implicit).

    Attributes:
        order: n_d >= 1, the differentiation order (outputs z_0 .. z_{n_d}).
        filtering_order: n_f >= 0; order + filtering_order <= 7 with the built-in gains.
        lipschitz: L, a bound on |f^(n_d+1)| (rad/s^(n_d+1)), one number or one per joint.
        gains: explicit lambda_0 .. lambda_n, or None for the non-recursive table.
        sample: "current" only: the implicit step solves with the sample at t_j.
    """

    filtering_order: int = 0
    sample: str = "current"

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.sample != "current":
            raise ValueError(f"sample: the implicit step solves with the sample at t_j: only 'current', got "
                             f"{self.sample!r}")  # fmt: skip


def root_py(A: np.ndarray, target: float) -> float:
    """The u > 0 with u^{n+1} + A_0 u^n + ... + A_n = target (> A_n), n + 1 = len(A)."""
    m = len(A)  # n + 1
    u = target ** (1.0 / m)  # each term alone reaching the target bounds the root from above
    for k in range(m - 1):
        u = min(u, (target / A[k]) ** (1.0 / (m - 1 - k)))
    for _ in range(NEWTON_STEPS):
        P, dP = 1.0, 0.0  # Horner, with the derivative alongside
        for k in range(m):
            dP = dP * u + P
            P = P * u + A[k]
        step = (P - target) / dP
        if not step > 0.0:  # convex from above: the steps shrink to zero, then rounding stops them
            break
        u -= step
    return u


root = jit(root_py)


def _implicit_joint_py(x: np.ndarray, p: np.ndarray, j: int, f: float, started: float) -> None:
    """One joint's implicit Euler step with the current sample f, in place on x (its last slot,
    the explicit scheme's previous sample, keeps f)."""
    n, nf, tau = int(p[0]), int(p[1]), p[2]
    m = n + 1
    c = p[4 + j * m : 4 + (j + 1) * m]
    x[m] = f
    if started == 0.0:
        for i in range(m):
            x[i] = 0.0
        x[nf] = f
        return
    # the predicted error p = sum tau^i x_i - tau^{n_f} f, and A_i = tau^{i+1} c_i
    A = np.zeros(m)
    pred, tp = 0.0, 1.0  # tp = tau^i
    for i in range(m):
        if i == nf:
            pred -= tp * f
        pred += tp * x[i]
        tp *= tau
        A[i] = tp * c[i]
    psi = np.zeros(m)
    if abs(pred) <= A[n]:  # e+ = 0: the sign's value that cancels the error
        psi[n] = pred / A[n]
    else:
        u = root(A, abs(pred))
        sign = 1.0 if pred > 0 else -1.0
        power = 1.0  # u^(n-i), from i = n down
        for i in range(n, -1, -1):
            psi[i] = sign * power
            power *= u
    # the back-substitution, from x_n down
    x[n] -= tau * c[n] * psi[n]
    for i in range(n - 1, -1, -1):
        x[i] += tau * (x[i + 1] - c[i] * psi[i])
        if i == nf - 1:
            x[i] -= tau * f


_implicit_joint = jit(_implicit_joint_py)


@jit
def _implicit_step(bus: np.ndarray, L: np.ndarray, params: np.ndarray, state: np.ndarray) -> None:
    """``LevantImplicit.update``: each joint's implicit step, output z_1."""
    nj = L[S.N_JOINTS]
    n, nf = int(params[0]), int(params[1])
    q, out = part(bus, L, S.Q_MEAS, nj), part(bus, L, S.QDOT_HAT, nj)
    started = state[nj * (n + 2)]
    for j in range(nj):
        at = j * (n + 2)
        _implicit_joint(state[at : at + n + 2], params, j, q[j], started)
        out[j] = state[at + nf + 1]
    state[nj * (n + 2)] = 1.0
    bus[L[S.F_HAT]] = np.nan
    part(bus, L, S.NORMAL_HAT, L[S.DIM])[:] = np.nan


class LevantImplicit(LevantFiltering):
    """Model-free velocity from joint positions; no discretisation chattering."""

    Config = ImplicitConfig

    #: update() and kernel() are levant-filtering's, with this module's step: uncompiled for
    #: update(), and its compiled kernel
    _joint = staticmethod(_implicit_joint_py)
    _step = staticmethod(_implicit_step)
