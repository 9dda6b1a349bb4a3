"""Explicit force control with active damping (Volpe and Khosla 1993), the motion along the tangent.

Along the normal, a force PI with the force fed forward, and damping of the tip's normal
velocity (the "active damping" that Volpe and Khosla found makes integral force control
robust on stiff surfaces); along the tangent, a PID on the tip's position:

    f_c = f_d + kP_f (f_d - f) + kI_f int (f_d - f) dt                      (force command, N)
    F   = -n (f_c + D_n n.v) - P_t (K_t e + D_t edot + Ki_t P_t int P_t e dt)
    tau = J^T F + g^(q) + the null space's joint PD                (controllers/task_space.py)

The tangential integral is the hybrid law's Ki (eq. 29) in task space: it takes up what the
model leaves (the joints' friction, a gravity error) along the path.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mjforce.controllers.joint_gains import check_damping_limit
from mjforce.controllers.task_space import (
    TaskSpaceController,
    add_null_space,
    errors,
    force_pi,
    inputs,
    joint_torque,
    null_space_scale,
    tangent,
)
from mjforce.plugins import dot, jit, non_negative_number, positive_number


@dataclass(frozen=True)
class ExplicitForceConfig:
    """Attributes:
    kP_f: the force error's proportional gain, N/N (Volpe and Khosla: below 1 on a stiff surface).
    kI_f: the force error's integral gain, 1/s.
    D_n: the active damping of the tip's normal velocity, N s/m.
    K_t, D_t: the tangential stiffness, N/m, and damping, N s/m.
    Ki_t: the tangential position integral gain, N/(m s).
    K_null, D_null: the null space's joint PD, N m/rad and N m s/rad (joints the task leaves free).
    damping_limit: the largest D_null T / I_j a null-space joint keeps (0 = off; controllers/joint_gains.py).
    """

    kP_f: float = 0.3
    kI_f: float = 50.0
    D_n: float = 50.0
    K_t: float = 3000.0
    D_t: float = 20.0
    Ki_t: float = 1500.0
    K_null: float = 100.0
    D_null: float = 10.0
    damping_limit: float = 0.0

    def __post_init__(self) -> None:
        check_damping_limit(self.damping_limit)
        for name in ("kP_f", "kI_f", "D_n", "D_t", "Ki_t", "K_null", "D_null"):
            non_negative_number(name, getattr(self, name))
        positive_number("K_t", self.K_t)


class ExplicitForce(TaskSpaceController):
    """Force PI with active damping along the normal, PID along the tangent (module docstring)."""

    Config = ExplicitForceConfig

    def params(self) -> np.ndarray:
        c = self.config
        own = [self.context.dt, c.kP_f, c.kI_f, c.D_n, c.K_t, c.D_t, c.Ki_t, c.K_null, c.D_null]
        return np.concatenate([own, null_space_scale(c, self.context)])

    def state_size(self) -> int:
        """[int (f_d - f) dt (N s), int P_t e dt (d, m s)]"""
        return 1 + self.context.task_dim


@jit
def _explicit_force(params, state, q, qdot, qd, qd_dot, qd_ddot, xd, tip, J, H, g, normal, f, f_d, tau):
    """``ExplicitForce``'s law (module docstring)."""
    dt, kP, kI, D_n, K_t, D_t, Ki_t, K0, D0 = params[0], params[1], params[2], params[3], params[4], params[5], \
        params[6], params[7], params[8]  # fmt: skip
    scale = params[9 : 9 + J.shape[1]]  # the null space's damping-limit factors
    d = J.shape[0]
    integral, work = state[1 : 1 + d], state[1 + d :]
    e, v, edot = errors(tip, xd, J, qdot, qd_dot, work)
    e_t, edot_t, i_t, F = work[3 * d : 4 * d], work[4 * d : 5 * d], work[5 * d : 6 * d], work[6 * d : 7 * d]
    f_c = force_pi(f, f_d, state, 0, kP, kI, dt)
    tangent(normal, e, e_t)
    tangent(normal, edot, edot_t)
    for a in range(d):
        integral[a] += e_t[a] * dt
    tangent(normal, integral, i_t)
    push = f_c + D_n * dot(normal, v)
    for a in range(d):
        F[a] = -normal[a] * push - K_t * e_t[a] - D_t * edot_t[a] - Ki_t * i_t[a]
    joint_torque(J, F, g, tau)
    add_null_space(J, q, qdot, qd, qd_dot, K0, D0, scale, tau, work[7 * d :])


@jit
def _explicit_force_step(bus: np.ndarray, L: np.ndarray, params: np.ndarray, state: np.ndarray) -> None:
    """``ExplicitForce.update`` on the step vector."""
    q, qdot, qd, qd_dot, qd_ddot, xd, tip, J, H, g, normal, f, f_d, tau = inputs(bus, L, params)
    _explicit_force(params, state, q, qdot, qd, qd_dot, qd_ddot, xd, tip, J, H, g, normal, f, f_d, tau)


ExplicitForce.law = _explicit_force
ExplicitForce.step = _explicit_force_step
