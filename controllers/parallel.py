"""Parallel force/position control (Chiaverini and Sciavicco 1993).

A position PD acts in every direction, unprojected, and a force PI along the normal (the
normal component of their vector force loop: the tangential force, friction, is not servoed);
the force loop's integral makes it win along the normal (where a position error cannot be undone against a
surface, the force integral grows until the force is right), while the position loop, having
no integral, yields there:

    f_c = f_d + kP_f (f_d - f) + kI_f int (f_d - f) dt                      (force command, N)
    F   = -K_x e - D_x edot - n f_c
    tau = J^T F + g^(q) + the null space's joint PD                (controllers/task_space.py)

Without a position integral, what the model leaves along the path (the joints' friction, a
gravity error) is held by K_x alone: a tangential error of that force over K_x.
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
)
from mjforce.plugins import jit, non_negative_number, positive_number


@dataclass(frozen=True)
class ParallelConfig:
    """Attributes:
    kP_f: the force error's proportional gain, N/N.
    kI_f: the force error's integral gain, 1/s (> 0: it is what makes the force loop dominate).
    K_x, D_x: the position loop's stiffness, N/m, and damping, N s/m, in every direction.
    K_null, D_null: the null space's joint PD, N m/rad and N m s/rad (joints the task leaves free).
    damping_limit: the largest D_null T / I_j a null-space joint keeps (0 = off; controllers/joint_gains.py).
    """

    kP_f: float = 0.3
    kI_f: float = 50.0
    K_x: float = 3000.0
    D_x: float = 20.0
    K_null: float = 100.0
    D_null: float = 10.0
    damping_limit: float = 0.0

    def __post_init__(self) -> None:
        check_damping_limit(self.damping_limit)
        for name in ("kP_f", "D_x", "K_null", "D_null"):
            non_negative_number(name, getattr(self, name))
        positive_number("kI_f", self.kI_f)
        positive_number("K_x", self.K_x)


class Parallel(TaskSpaceController):
    """Position PD and force PI side by side (module docstring)."""

    Config = ParallelConfig

    def params(self) -> np.ndarray:
        c = self.config
        own = [self.context.dt, c.kP_f, c.kI_f, c.K_x, c.D_x, c.K_null, c.D_null]
        return np.concatenate([own, null_space_scale(c, self.context)])

    def state_size(self) -> int:
        """[int (f_d - f) dt, N s]"""
        return 1


@jit
def _parallel(params, state, q, qdot, qd, qd_dot, qd_ddot, xd, tip, J, H, g, normal, f, f_d, tau):
    """``Parallel``'s law (module docstring)."""
    dt, kP, kI, K_x, D_x, K0, D0 = params[0], params[1], params[2], params[3], params[4], params[5], params[6]
    scale = params[7 : 7 + J.shape[1]]  # the null space's damping-limit factors
    d = J.shape[0]
    work = state[1:]
    e, _, edot = errors(tip, xd, J, qdot, qd_dot, work)
    F = work[3 * d : 4 * d]
    f_c = force_pi(f, f_d, state, 0, kP, kI, dt)
    for a in range(d):
        F[a] = -K_x * e[a] - D_x * edot[a] - normal[a] * f_c
    joint_torque(J, F, g, tau)
    add_null_space(J, q, qdot, qd, qd_dot, K0, D0, scale, tau, work[4 * d :])


@jit
def _parallel_step(bus: np.ndarray, L: np.ndarray, params: np.ndarray, state: np.ndarray) -> None:
    """``Parallel.update`` on the step vector."""
    q, qdot, qd, qd_dot, qd_ddot, xd, tip, J, H, g, normal, f, f_d, tau = inputs(bus, L, params)
    _parallel(params, state, q, qdot, qd, qd_dot, qd_ddot, xd, tip, J, H, g, normal, f, f_d, tau)


Parallel.law = _parallel
Parallel.step = _parallel_step
