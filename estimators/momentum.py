"""The generalised-momentum observer of the contact force (De Luca and Mattone 2005; Haddadin,
De Luca and Albu-Schaeffer 2017, sec. 4.2): how torque-controlled arms sense external forces.

With the model of eq. (1), H(q) qddot + C(q, qdot) qdot + g(q) = tau + tau_ext - tau_F, the
momentum p = H(q) qdot obeys pdot = tau + C^T(q, qdot) qdot - g(q) - tau_F + tau_ext
(Hdot = C + C^T), and the residual

    r(t) = K ( p(t) - p(0) - int_0^t (tau + C^T qdot - g - tau_F + r) ds ),    K = diag(K_i) > 0,

obeys rdot = K (tau_ext - r): each joint's r is tau_ext through a first-order low-pass of
bandwidth K_i (rad/s), with no acceleration and no inverse of H. In contact, tau_ext = J^T F
with F = lambda J_phix the surface's push on the tip, so the estimates are

    F_hat = J^-T r (least squares when the robot has more joints than task dimensions;
            ``Estimate.force_vector``),
    force_N = |F_hat|,   normal = F_hat / |F_hat|   (as GPI's eq. (19) reads its force).

With surface friction F_hat holds the friction force too, and the normal tilts by its angle.

It needs the joint velocity: a scenario runs it as its [observer], given the [estimator]'s
(Levant's, a Kalman filter's, ...) in ``Measurement.qdot_estimate``, so that a model-free
velocity and a model-based force make one scheme without a force sensor.

Discrete time (step tau, the torque held over it; here a choice of ours, the papers being in
continuous time): the integral of C^T qdot is where a discretisation usually differentiates H
or forms C. Writing C^T qdot - g = Hdot qdot - (C qdot + g) and integrating Hdot qdot by the
trapezoidal rule over a step, H's change exactly, the momentum's terms combine into the
average mass matrix times the velocity's change:

    Delta_k = 1/2 (H_k + H_{k-1}) (v_k - v_{k-1}) - tau (tau_{k-1} - tau_F(v_{k-1}) - b_{k-1}),
    b = C(q, v) v + g(q) at the last step's (q, v)      (the loop's "bias" term),
    r_k = (r_{k-1} + K Delta_k) / (1 + K tau)           (the residual's own term implicit: stable
                                                          for every K, the filter's exact pole
                                                          1 / (1 + K tau) per step),

with v the given velocity and tau_F = Fc sign(v) + D v the model's joint friction (``friction``;
its Coulomb part at a noisy v near zero is what this observer pays for not knowing the truth).
On the first step r = 0.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mjforce.plugins import (
    Estimate,
    Estimator,
    EstimatorContext,
    Kernel,
    Measurement,
    flag,
    floats,
    jit,
    matrix,
    part,
    per_joint,
    positive,
    transpose_solve_into,
    transpose_solve_work,
)
from mjforce.plugins import signals as S

#: below this |F_hat| (N) the direction is noise: the normal estimate keeps its last value
MIN_FORCE_N = 1e-6


@dataclass(frozen=True)
class MomentumConfig:
    """Parameters of the momentum observer.

    Attributes:
        gain: K, each joint's residual bandwidth, rad/s (1 / time constant); one or one per joint.
        friction: subtract the model's joint friction Fc sign(v) + D v at the given velocity.
        initial_normal: the normal estimate until a force is seen, task space (unit or not);
            unset: the task space's last axis (y on the planar arm, z in 3-D).
    """

    gain: float | tuple[float, ...] = 50.0
    friction: bool = True
    initial_normal: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        positive("gain", self.gain)
        flag("friction", self.friction)
        if self.initial_normal is not None:
            v = floats("initial_normal", self.initial_normal)
            if not np.linalg.norm(v) > 0:
                raise ValueError(f"initial_normal must not be zero, got {self.initial_normal!r}")


class MomentumObserver(Estimator):
    """The contact force and normal from the momentum residual; the velocity is the one given."""

    Config = MomentumConfig
    estimates_force = True
    estimates_normal = True
    needs_velocity = True

    def __init__(self, config: MomentumConfig, context: EstimatorContext) -> None:
        super().__init__(config, context)
        n, d = context.n, context.task_dim
        normal = np.eye(d)[d - 1] if config.initial_normal is None else np.asarray(config.initial_normal, dtype=float)
        if len(normal) != d:
            raise ValueError(f"initial_normal must have {d} entries (task space), got {len(normal)}")
        dyn = context.dynamics
        self._K = per_joint("gain", config.gain, n)
        on = 1.0 if config.friction else 0.0
        #: [dt, then K (n), Fc (n), D (n x n) (zeros without friction), the initial normal (d)]
        unit = normal / np.linalg.norm(normal)
        self._p = np.concatenate([[context.dt], self._K, on * dyn.coulomb, on * dyn.D.ravel(), unit])
        self.reset()

    def reset(self) -> None:
        n, d = self.context.n, self.context.task_dim
        # [started, r (n), H_prev (n n), v_prev (n), q_prev (n), normal (d), scratch]
        self._state = np.zeros(1 + 3 * n + n * n + d + n + transpose_solve_work(n, d))
        self._state[1 + 3 * n + n * n : 1 + 3 * n + n * n + d] = self._p[-d:]

    def update(self, m: Measurement) -> Estimate:
        if m.qdot_estimate is None:
            raise ValueError("the momentum observer needs a velocity: run it as a scenario's [observer]")
        n, d = self.context.n, self.context.task_dim
        dyn = self.context.dynamics
        q, v = np.asarray(m.q, dtype=float), np.asarray(m.qdot_estimate, dtype=float)
        H = dyn.mass_matrix(q)
        st = self._state
        # C(q, v) v + g(q) at the last step's (q, v): what the loop's "bias" term gives the kernel
        v_prev, q_prev = st[1 + n + n * n : 1 + 2 * n + n * n], st[1 + 2 * n + n * n : 1 + 3 * n + n * n]
        bias = dyn.bias(q_prev, v_prev) if st[0] != 0.0 else np.zeros(n)
        J = dyn.tip_jacobian(q)[:d]
        tau = np.asarray(m.tau, dtype=float)
        force, normal = _momentum_core_py(st, self._p, n, d, H, v, q, tau, bias, J)  # the kernel's code, uncompiled
        vector = st[1 + 3 * n + n * n + d : 1 + 3 * n + n * n + 2 * d]  # F_hat, in the state's scratch
        return Estimate(qdot=v.copy(), force_N=float(force), normal=normal.copy(), force_vector=vector.copy())

    def kernel(self) -> Kernel:
        return Kernel(_momentum_step, self._p.copy(), self._state.copy(), frozenset({"H", "J", "bias"}))


def _momentum_core_py(st: np.ndarray, p: np.ndarray, n: int, d: int, H: np.ndarray, v: np.ndarray, q: np.ndarray,
                      tau: np.ndarray, bias: np.ndarray, Jt: np.ndarray) -> tuple[float, np.ndarray]:  # fmt: skip
    """One step on the state st (module docstring), shared by update() and the kernel: returns
    force_N and the normal estimate (a view of the state)."""
    dt = p[0]
    K, Fc = p[1 : 1 + n], p[1 + n : 1 + 2 * n]
    D = matrix(p[1 + 2 * n : 1 + 2 * n + n * n], n, n)
    r = st[1 : 1 + n]
    H_prev = matrix(st[1 + n : 1 + n + n * n], n, n)
    v_prev = st[1 + n + n * n : 1 + 2 * n + n * n]
    q_prev = st[1 + 2 * n + n * n : 1 + 3 * n + n * n]
    at = 1 + 3 * n + n * n
    normal = st[at : at + d]
    F = st[at + d : at + d + n]  # scratch: F_hat (d <= n entries used)
    work = st[at + d + n :]
    if st[0] != 0.0:
        for i in range(n):
            dv = 0.0
            for j in range(n):
                dv += 0.5 * (H[i, j] + H_prev[i, j]) * (v[j] - v_prev[j])
            visc = 0.0
            for j in range(n):
                visc += D[i, j] * v_prev[j]
            s = 1.0 if v_prev[i] > 0 else (-1.0 if v_prev[i] < 0 else 0.0)
            friction = Fc[i] * s + visc
            delta = dv - dt * ((tau[i] - friction) - bias[i])
            r[i] = (r[i] + K[i] * delta) / (1.0 + K[i] * dt)
    st[0] = 1.0
    for i in range(n):
        for j in range(n):
            H_prev[i, j] = H[i, j]
        v_prev[i], q_prev[i] = v[i], q[i]
    transpose_solve_into(Jt, r, F[:d], work)
    f2 = 0.0
    for a in range(d):
        f2 += F[a] * F[a]
    force = np.sqrt(f2)
    if force > MIN_FORCE_N:
        for a in range(d):
            normal[a] = F[a] / force
    return force, normal


_momentum_core = jit(_momentum_core_py)


@jit
def _momentum_step(bus: np.ndarray, L: np.ndarray, params: np.ndarray, state: np.ndarray) -> None:
    """``MomentumObserver.update``: the given velocity (QDOT_GIVEN) through, force and normal out."""
    n, d = L[S.N_JOINTS], L[S.DIM]
    q, v = part(bus, L, S.Q_MEAS, n), part(bus, L, S.QDOT_GIVEN, n)
    H = matrix(part(bus, L, S.H, n * n), n, n)
    Jt = matrix(part(bus, L, S.J, d * n), d, n)
    force, normal = _momentum_core(state, params, n, d, H, v, q, part(bus, L, S.TAU_PREV, n),
                                   part(bus, L, S.BIAS, n), Jt)  # fmt: skip
    # the next step's bias term at this step's (q, v)
    q_model, v_model, out = part(bus, L, S.Q_MODEL, n), part(bus, L, S.V_MODEL, n), part(bus, L, S.QDOT_HAT, n)
    for j in range(n):
        q_model[j], v_model[j], out[j] = q[j], v[j], v[j]
    bus[L[S.F_HAT]] = force
    part(bus, L, S.NORMAL_HAT, d)[:] = normal
    at = 1 + 3 * n + n * n + d  # F_hat, in the state's scratch
    part(bus, L, S.F_HAT_VEC, d)[:] = state[at : at + d]
