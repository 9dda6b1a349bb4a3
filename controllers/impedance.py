"""Impedance control (Hogan 1985) with force tracking by reference adaptation (Seraji and
Colbaugh 1997).

The tip behaves as a spring and a damper about a reference x_r, stiff along the tangent and
chosen along the normal; the arm's own inertia is the target's (no force feedback shapes it):

    F   = -(K_t P_t + K_n n n^T)(x - x_r) - (D_t P_t + D_n n n^T) edot
    tau = J^T F + g^(q) + the null space's joint PD                (controllers/task_space.py)

Force tracking moves the reference into the surface along the normal, x_r = x_d - n delta,
by the depth that makes the spring press with f_d, corrected by the integral of the force
error (the integral form of Seraji and Colbaugh's direct adaptive scheme):

    delta = f_d / K_n + k_a int (f_d - f) dt                            (m)

On a rigid surface the force is then K_n delta: the integral's pole is K_n k_a (1/s).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mjforce.controllers.joint_gains import check_damping_limit
from mjforce.controllers.task_space import (
    TaskSpaceController,
    add_null_space,
    errors,
    inputs,
    integrate_force_error,
    joint_torque,
    null_space_scale,
)
from mjforce.plugins import dot, jit, non_negative_number, positive_number


@dataclass(frozen=True)
class ImpedanceConfig:
    """Attributes:
    K_t, K_n: the tangential and the normal stiffness, N/m.
    D_t, D_n: the tangential and the normal damping, N s/m.
    k_a: the reference's adaptation gain, m/(N s) (0: the feed-forward depth only).
    K_null, D_null: the null space's joint PD, N m/rad and N m s/rad (joints the task leaves free).
    damping_limit: the largest D_null T / I_j a null-space joint keeps (0 = off; controllers/joint_gains.py).
    """

    K_t: float = 3000.0
    K_n: float = 3000.0
    D_t: float = 20.0
    D_n: float = 50.0
    k_a: float = 0.01
    K_null: float = 100.0
    D_null: float = 10.0
    damping_limit: float = 0.0

    def __post_init__(self) -> None:
        check_damping_limit(self.damping_limit)
        for name in ("K_t", "K_n"):
            positive_number(name, getattr(self, name))
        for name in ("D_t", "D_n", "k_a", "K_null", "D_null"):
            non_negative_number(name, getattr(self, name))


class Impedance(TaskSpaceController):
    """A spring-damper tip about an adapted reference (module docstring)."""

    Config = ImpedanceConfig

    def params(self) -> np.ndarray:
        c = self.config
        own = [self.context.dt, c.K_t, c.K_n, c.D_t, c.D_n, c.k_a, c.K_null, c.D_null]
        return np.concatenate([own, null_space_scale(c, self.context)])

    def state_size(self) -> int:
        """[int (f_d - f) dt, N s]"""
        return 1


@jit
def _impedance(params, state, q, qdot, qd, qd_dot, qd_ddot, xd, tip, J, H, g, normal, f, f_d, tau):
    """``Impedance``'s law (module docstring)."""
    dt, K_t, K_n, D_t, D_n, k_a, K0, D0 = params[0], params[1], params[2], params[3], params[4], params[5], \
        params[6], params[7]  # fmt: skip
    scale = params[8 : 8 + J.shape[1]]  # the null space's damping-limit factors
    d = J.shape[0]
    work = state[1:]
    e, _, edot = errors(tip, xd, J, qdot, qd_dot, work)
    F = work[3 * d : 4 * d]
    integrate_force_error(f, f_d, state, 0, dt)
    delta = f_d / K_n + k_a * state[0]
    s = dot(normal, e)
    e_n = s + delta  # (x - x_r) . n, with x_r = x_d - n delta
    edot_n = dot(normal, edot)
    for a in range(d):  # P_t (x - x_r) = P_t e, for x_r - x_d lies along n
        F[a] = -K_t * (e[a] - normal[a] * s) - K_n * normal[a] * e_n - D_t * (edot[a] - normal[a] * edot_n) \
            - D_n * normal[a] * edot_n  # fmt: skip
    joint_torque(J, F, g, tau)
    add_null_space(J, q, qdot, qd, qd_dot, K0, D0, scale, tau, work[4 * d :])


@jit
def _impedance_step(bus: np.ndarray, L: np.ndarray, params: np.ndarray, state: np.ndarray) -> None:
    """``Impedance.update`` on the step vector."""
    q, qdot, qd, qd_dot, qd_ddot, xd, tip, J, H, g, normal, f, f_d, tau = inputs(bus, L, params)
    _impedance(params, state, q, qdot, qd, qd_dot, qd_ddot, xd, tip, J, H, g, normal, f, f_d, tau)


Impedance.law = _impedance
Impedance.step = _impedance_step
