"""The hybrid position/force control law (paper eqs. 29-34).

    tau = -Kp e1 - Kv (q^_2 - qd_dot) - Q^ Ki int_0^t e1 - J^_phi^T lambda_d
          + J^_phi^+ kFi DeltaF                                          (29)
    J^_phi   = J^_phix J(q)                    (30; a 1 x n row)
    J^_phi^+ = J^_phi^T (J^_phi J^_phi^T)^-1   (31)
    Q^       = I - J^_phi^+ J^_phi             (32; projects onto the tangent)
    Delta lambda = lambda^ - lambda_d          (33)
    DeltaF   = int_0^t Delta lambda            (34)

with e1 = q - qd. There is no gravity term: the integral terms absorb it.
Signs follow model (1) with phi > 0 outside and J_phix the outward normal:
the surface pushes the tip outward, so pressing needs tau ~ -J_phi^T lambda_d,
and too much force (Delta lambda > 0) adds +J_phi^+ kFi DeltaF, outward.

The integrals are accumulated by the rectangle rule at the control period,
with the current sample (backward Euler).

Friction feed-forward (an option, not the paper's; off by default): with
surface friction the tip is held back by mu lambda along its sliding
direction, which the law's integral only learns slowly. With mu_hat > 0 the
law adds the torque that pushes the tip along the planned tip velocity
v_d = J(q) qd_dot with mu_hat lambda_d,

    tau_F = J(q)^T v_d mu_hat lambda_d / max(|v_d|, v_eps)

(v_eps = friction_speed_m_s makes it fade smoothly to zero where the plan
stops, instead of switching sign).

Gravity feed-forward (an option, not the paper's; off by default): tau += g^(q), the
model's gravity at the measured q. The law's integrals absorb gravity along the surface, and
the force integral its normal part, but only at the force integral's slow pole: a task that
makes contact from free space (``task.approach_m``) holds the arm's weight by a position
error until contact and hands it to the force loop at the switch, a force error that takes
that pole's time to go. With the feed-forward no weight is handed over.

Deflection compensation (an option, not the paper's; off by default; it asks for the elastic
model): with elastic joints read on the motor side (mjforce.world.elastic) the encoders give the
motor angles theta, and the links sit K^-1 tau_s away from them, tau_s the springs' torque; a law
that holds theta on the plan leaves the links off it by the springs' static deflection. With
``deflection_compensation`` the law's position error is the links' estimate's,

    e1 = theta - K^-1 (g^(theta) - J^_phi^T lambda_d) - qd

the springs' static torque under the model's gravity and the desired contact force (eq. 29's own
-J^_phi^T lambda_d: the usual static compensation of elastic joints, De Luca, Siciliano and
Zollo 2005, with the contact's part added; g^ at theta for q, a second-order difference), K
the springs' stiffness: the law's only use of the elastic model.

Damping limit (an option, not the paper's; off by default): ``damping_limit`` = kappa > 0 scales
down Kp, Kv and Ki together on each joint too light for Kv at the control rate (Kv_j T / I_j >
kappa; controllers/joint_gains.py).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mjforce.controllers.joint_gains import check_damping_limit, damping_scale
from mjforce.plugins import (
    ControlInput,
    Controller,
    ControllerContext,
    Kernel,
    dot,
    jit,
    matrix,
    matvec,
    part,
    per_joint,
    positive,
    positive_number,
)
from mjforce.plugins import signals as S


@dataclass(frozen=True)
class HybridConfig:
    """Gains of eq. (29), diagonal; each one number or one per joint.

    Attributes:
        Kp: the position gain, N m/rad.
        Kv: the velocity gain, N m s/rad.
        Ki: the position integral gain, N m/(rad s).
        kFi: the force integral gain, m^2/s (DeltaF in N s, through J^_phi^+ in rad/m, to a torque
            in N m). In a rigid contact that torque changes the force by its own value over
            J_phi J_phi^T (m^2), so the force integral's pole is kFi / (J_phi J_phi^T) 1/s, which
            depends on the posture (the paper's 0.5 on its path gives 1.9 to 7.1 1/s).
        mu_hat: the surface friction coefficient the feed-forward assumes (0 = none; module docstring).
        friction_speed_m_s: v_eps, the tip speed below which the feed-forward fades out, m/s.
        gravity_feedforward: add the model's gravity torque g^(q) (module docstring).
        damping_limit: kappa, the largest Kv_j T / I_j a joint keeps (dimensionless; 0 = the gains
            as given; module docstring).
        deflection_compensation: elastic joints with motor-side encoders: the position error of
            the links' estimate theta - K^-1 (g^(theta) - J^_phi^T lambda_d) (module docstring).
    """

    Kp: float | tuple[float, ...] = 1000.0
    Kv: float | tuple[float, ...] = 10.0
    Ki: float | tuple[float, ...] = 990.0
    kFi: float = 0.5
    mu_hat: float = 0.0
    friction_speed_m_s: float = 1e-3
    gravity_feedforward: bool = False
    damping_limit: float = 0.0
    deflection_compensation: bool = False

    def __post_init__(self) -> None:
        for name in ("Kp", "Kv", "Ki"):
            positive(name, getattr(self, name))
        positive_number("kFi", self.kFi)
        if isinstance(self.mu_hat, bool) or not isinstance(self.mu_hat, int | float) or not 0 <= self.mu_hat < 10:
            raise ValueError(f"mu_hat must be >= 0 and < 10, got {self.mu_hat!r}")
        positive_number("friction_speed_m_s", self.friction_speed_m_s)
        for name in ("gravity_feedforward", "deflection_compensation"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"{name} must be true or false, got {getattr(self, name)!r}")
        check_damping_limit(self.damping_limit)


class HybridController(Controller):
    """Position tracking along the surface and force tracking across it."""

    Config = HybridConfig
    needs_force = True
    needs_normal = True

    def __init__(self, config: HybridConfig, context: ControllerContext) -> None:
        super().__init__(config, context)
        n = context.n
        self.Kp = per_joint("Kp", config.Kp, n)
        self.Kv = per_joint("Kv", config.Kv, n)
        self.Ki = per_joint("Ki", config.Ki, n)
        scale = damping_scale(self.Kv, context, config.damping_limit)  # ones with the limit off: the gains as given
        self.Kp, self.Kv, self.Ki = self.Kp * scale, self.Kv * scale, self.Ki * scale
        # K^-1 per joint for the deflection compensation (zeros without it)
        self.compliance = np.zeros(n)
        if config.deflection_compensation:
            if len(context.motor_stiffness_Nm_per_rad) != n:
                raise ValueError(
                    "deflection_compensation needs elastic joints read on the motor side "
                    "(actuators.joint_stiffness_Nm_per_rad, actuators.encoder_side = 'motor')"
                )
            self.compliance = 1.0 / np.asarray(context.motor_stiffness_Nm_per_rad, dtype=float)
        self._eye = np.eye(n)
        self.reset()

    def reset(self) -> None:
        self.int_e1 = np.zeros(self.context.n)  # rad s
        self.delta_F = 0.0  # N s, eq. (34)

    def constraint_row(self, q: np.ndarray, normal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """J^_phi = J^_phix J(q) (eq. 30) and J^_phi^+ = J^_phi^T (J^_phi J^_phi^T)^-1 (eq. 31)."""
        Jphi = matvec(self.context.dynamics.tip_jacobian(q)[: self.context.task_dim].T, normal)
        return Jphi, Jphi / dot(Jphi, Jphi)

    def projections(self, q: np.ndarray, normal: np.ndarray) -> tuple[np.ndarray, ...]:
        """J^_phi, J^_phi^+ and the matrix Q^ = I - J^_phi^+ J^_phi of eq. (32)."""
        Jphi, Jphi_pinv = self.constraint_row(q, normal)
        return Jphi, Jphi_pinv, self._eye - np.outer(Jphi_pinv, Jphi)

    def update(self, u: ControlInput) -> np.ndarray:
        if u.force_N is None or u.normal is None:
            raise ValueError("the hybrid controller needs a contact force and a surface normal")
        dt, ref = self.context.dt, u.ref
        Jphi, Jphi_pinv = self.constraint_row(u.q, u.normal)
        e1 = u.q - ref.qd
        if self.config.deflection_compensation:  # the links' estimate's error (module docstring)
            e1 = u.q - self.compliance * (self.context.dynamics.gravity(u.q) - Jphi * ref.force_N) - ref.qd
        self.int_e1 += e1 * dt
        self.delta_F += (u.force_N - ref.force_N) * dt  # eqs. (33)-(34)
        integral = self.Ki * self.int_e1
        projected = integral - Jphi_pinv * dot(Jphi, integral)  # Q^ v = v - J^+ (J_phi v), eq. (32)
        tau = (
            -self.Kp * e1
            - self.Kv * (u.qdot - ref.qd_dot)
            - projected
            - Jphi * ref.force_N
            + Jphi_pinv * (self.config.kFi * self.delta_F)
        )
        if self.config.mu_hat > 0.0:  # the friction feed-forward (module docstring)
            J = np.ascontiguousarray(self.context.dynamics.tip_jacobian(u.q)[: self.context.task_dim])
            v_d = matvec(J, ref.qd_dot)
            scale = (
                self.config.mu_hat * ref.force_N / max(float(np.sqrt(dot(v_d, v_d))), self.config.friction_speed_m_s)
            )
            tau = tau + matvec(np.ascontiguousarray(J.T), v_d) * scale
        if self.config.gravity_feedforward:
            tau = tau + self.context.dynamics.gravity(u.q)
        return tau

    def kernel(self) -> Kernel:
        """params: [dt, kFi, mu_hat, v_eps, Kp (n), Kv (n), Ki (n), gravity feed-forward, deflection
        compensation, K^-1 (n)]; state: [delta_F, int_e1 (n), scratch for v_d (d), e1 (n)]."""
        c, n = self.config, self.context.n
        params = np.concatenate([[self.context.dt, c.kFi, c.mu_hat, c.friction_speed_m_s], self.Kp, self.Kv, self.Ki,
                                 [float(c.gravity_feedforward), float(c.deflection_compensation)],
                                 self.compliance])  # fmt: skip
        terms = frozenset({"J", "g"}) if c.gravity_feedforward or c.deflection_compensation else frozenset({"J"})
        return Kernel(_hybrid_step, params, np.zeros(1 + n + self.context.task_dim + n), terms)


@jit
def _hybrid_step(bus: np.ndarray, L: np.ndarray, params: np.ndarray, state: np.ndarray) -> None:
    """``HybridController.update``: eq. (29) with eqs. (30)-(34)."""
    n, d = L[S.N_JOINTS], L[S.DIM]
    dt, kFi, mu_hat, v_eps = params[0], params[1], params[2], params[3]
    Kp, Kv, Ki = params[4 : 4 + n], params[4 + n : 4 + 2 * n], params[4 + 2 * n : 4 + 3 * n]
    int_e1, e1 = state[1 : 1 + n], state[1 + n + d : 1 + 2 * n + d]
    q, qdot, tau = part(bus, L, S.Q_MEAS, n), part(bus, L, S.QDOT_HAT, n), part(bus, L, S.TAU, n)
    qd, qd_dot = part(bus, L, S.QD, n), part(bus, L, S.QD_DOT, n)
    normal, Jx = part(bus, L, S.NORMAL_USED, d), matrix(part(bus, L, S.J, d * n), d, n)
    f_d = bus[L[S.F_D]]
    state[0] += (bus[L[S.F_USED]] - f_d) * dt  # eqs. (33)-(34)
    # J^_phi = J^_phix J (eq. 30), into tau for now; |J^_phi|^2 for J^_phi^+ (eq. 31)
    norm2 = 0.0
    for j in range(n):
        acc = 0.0
        for a in range(d):
            acc += normal[a] * Jx[a, j]
        tau[j] = acc
        norm2 += acc * acc
    if params[5 + 3 * n] != 0.0:  # the deflection compensation: theta - K^-1 (g^ - J^_phi^T f_d)
        g, compliance = part(bus, L, S.G, n), params[6 + 3 * n : 6 + 4 * n]
        for j in range(n):
            e1[j] = q[j] - compliance[j] * (g[j] - tau[j] * f_d) - qd[j]
    else:
        for j in range(n):
            e1[j] = q[j] - qd[j]
    along = 0.0  # J^_phi (Ki int e1), for Q^ = I - J^_phi^+ J^_phi (eq. 32)
    for j in range(n):
        int_e1[j] += e1[j] * dt
        along += tau[j] * (Ki[j] * int_e1[j])
    for j in range(n):
        Jphi = tau[j]
        pinv = Jphi / norm2
        projected = Ki[j] * int_e1[j] - pinv * along
        tau[j] = -Kp[j] * e1[j] - Kv[j] * (qdot[j] - qd_dot[j]) - projected - Jphi * f_d + pinv * (kFi * state[0])
    if mu_hat > 0.0:  # the friction feed-forward: tau += J^T v_d mu_hat f_d / max(|v_d|, v_eps)
        v_d = state[1 + n : 1 + n + d]
        speed2 = 0.0
        for a in range(d):
            acc = 0.0
            for j in range(n):
                acc += Jx[a, j] * qd_dot[j]
            v_d[a] = acc
            speed2 += acc * acc
        scale = mu_hat * f_d / max(math.sqrt(speed2), v_eps)
        for j in range(n):
            acc = 0.0
            for a in range(d):
                acc += Jx[a, j] * v_d[a]
            tau[j] = tau[j] + acc * scale
    if params[4 + 3 * n] != 0.0:  # the gravity feed-forward: tau += g^(q)
        g = part(bus, L, S.G, n)
        for j in range(n):
            tau[j] = tau[j] + g[j]
