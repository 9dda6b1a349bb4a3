"""Admittance control over an inner joint position loop: force control the way position-
controlled arms (the UR5 among them) do it.

An outer admittance turns the force error into a motion of the position reference along the
normal, s_a (m, outward): a mass and a damper (and, if asked, a spring) driven by the force error,

    M_a s_a'' + D_a s_a' + K_a s_a = f - f_d                             (too much force: back off)

updated every ``outer_period_s`` T (held between), by backward Euler in the rate (stable for
any T; explicit Euler needs T < 2 M_a / D_a, 2 ms with the defaults):

    s_a' <- (s_a' + T (f - f_d - K_a s_a) / M_a) / (1 + T D_a / M_a),    s_a <- s_a + T s_a'

The reference is pushed into the surface by
the depth at which the inner loop's own stiffness presses with f_d (``feedforward``), so the
admittance only corrects; and it moves the plan's joints along the inner loop's compliance, not
along J^+ n, so that the inner loop's spring presses along the normal only (a joint spring is
not isotropic: moved by J^+ n s, its force has a tangential part that pushes the tip sideways;
1.7 mm on the paper's path with its gains):

    s   = s_a - f_d / k_n,    k_n = 1 / (n^T J Kp^-1 J^T n)     (N/m, the inner loop's stiffness
                                                                   along the normal)
    w   = k_n Kp^-1 J^T n                                       (rad/m; Kp w = k_n J^T n, so the
                                                                   inner loop's torque is J^T n k_n s)
    q_c = qd + w s,    qdot_c = qd_dot + w s_a'                 (the plan's joints, moved)

The inner loop is a joint PD with gravity compensation at the control rate (the position
servo of an industrial arm):

    tau = g^(q) - Kp (q - q_c) - Kv (qdot^ - qdot_c)

With K_a = 0 (the default) the force error is integrated: on a rigid surface the force loop's
pole is k_n / D_a (1/s) for M_a = 0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mjforce.controllers.joint_gains import check_damping_limit, damping_scale
from mjforce.controllers.task_space import TaskSpaceController, inputs
from mjforce.plugins import flag, jit, non_negative_number, per_joint, positive, positive_number


@dataclass(frozen=True)
class AdmittanceConfig:
    """Attributes:
    M_a: the admittance's mass, kg (0: a damper alone).
    D_a: its damping, N s/m.
    K_a: its spring, N/m (0: the force error is integrated, no steady error).
    outer_period_s: the admittance's period, s (a whole number of control periods; 0: every one).
    feedforward: push the reference in by f_d / k_n (module docstring).
    Kp: the inner joint loop's stiffness, N m/rad (one number or one per joint).
    Kv: the inner joint loop's damping, N m s/rad (one number or one per joint).
    damping_limit: the largest Kv_j T / I_j an inner joint keeps, its Kp and Kv scaled down
        together past it (0 = off; controllers/joint_gains.py).
    """

    M_a: float = 1.0
    D_a: float = 1000.0
    K_a: float = 0.0
    outer_period_s: float = 0.0
    feedforward: bool = True
    Kp: float | tuple[float, ...] = 500.0
    Kv: float | tuple[float, ...] = 5.0
    damping_limit: float = 0.0

    def __post_init__(self) -> None:
        for name in ("M_a", "K_a", "outer_period_s"):
            non_negative_number(name, getattr(self, name))
        positive_number("D_a", self.D_a)
        flag("feedforward", self.feedforward)
        positive("Kp", self.Kp)
        positive("Kv", self.Kv)
        check_damping_limit(self.damping_limit)


class Admittance(TaskSpaceController):
    """An outer admittance moving an inner joint position loop's reference (module docstring)."""

    Config = AdmittanceConfig

    def params(self) -> np.ndarray:
        """[dt, M_a, D_a, K_a, control periods per admittance update, feedforward, Kp (n), Kv (n)]"""
        c, dt, n = self.config, self.context.dt, self.context.n
        every = max(1, round(c.outer_period_s / dt))
        if c.outer_period_s > 0 and not math.isclose(every * dt, c.outer_period_s, rel_tol=1e-9):
            raise ValueError(
                f"outer_period_s must be a whole number of control periods ({dt} s), got {c.outer_period_s}"
            )
        Kv = per_joint("Kv", c.Kv, n)
        scale = damping_scale(Kv, self.context, c.damping_limit)  # ones with the limit off: the gains as given
        return np.concatenate([[dt, c.M_a, c.D_a, c.K_a, every, float(c.feedforward)], per_joint("Kp", c.Kp, n) * scale,
                               Kv * scale])  # fmt: skip

    def state_size(self) -> int:
        """[s_a (m), s_a' (m/s), steps so far, s (m), s' (m/s) held]"""
        return 5


@jit
def _admittance(params, state, q, qdot, qd, qd_dot, qd_ddot, xd, tip, J, H, g, normal, f, f_d, tau):
    """``Admittance``'s law (module docstring)."""
    dt, M_a, D_a, K_a, every, ff = params[0], params[1], params[2], params[3], int(params[4]), params[5]
    n = J.shape[1]
    Kp, Kv = params[6 : 6 + n], params[6 + n : 6 + 2 * n]
    d = J.shape[0]
    w = state[5 : 5 + n]
    compliance = 0.0  # n^T J Kp^-1 J^T n, m/N
    for j in range(n):
        acc = 0.0
        for a in range(d):
            acc += J[a, j] * normal[a]
        w[j] = acc / Kp[j]
        compliance += acc * w[j]
    k_n = 1.0 / compliance
    for j in range(n):
        w[j] *= k_n
    if int(state[2]) % every == 0:  # the outer loop: the admittance, then the reference it holds
        T, err = every * dt, f - f_d
        if M_a > 0.0:  # backward Euler in s_a': stable for any T (explicit Euler needs T < 2 M_a / D_a)
            state[1] = (state[1] + (err - K_a * state[0]) * T / M_a) / (1.0 + T * D_a / M_a)
        else:
            state[1] = (err - K_a * state[0]) / D_a
        state[0] += state[1] * T
        state[3] = state[0] - f_d / k_n if ff != 0.0 else state[0]
        state[4] = state[1]
    state[2] += 1.0
    for j in range(n):
        qc = qd[j] + w[j] * state[3]
        qc_dot = qd_dot[j] + w[j] * state[4]
        tau[j] = g[j] - Kp[j] * (q[j] - qc) - Kv[j] * (qdot[j] - qc_dot)


@jit
def _admittance_step(bus: np.ndarray, L: np.ndarray, params: np.ndarray, state: np.ndarray) -> None:
    """``Admittance.update`` on the step vector."""
    q, qdot, qd, qd_dot, qd_ddot, xd, tip, J, H, g, normal, f, f_d, tau = inputs(bus, L, params)
    _admittance(params, state, q, qdot, qd, qd_dot, qd_ddot, xd, tip, J, H, g, normal, f, f_d, tau)


Admittance.law = _admittance
Admittance.step = _admittance_step
Admittance.terms = frozenset({"kinematics"})
