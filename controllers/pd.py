"""A joint PD law with gravity compensation, for free-motion scenarios and tests:

tau = g(q) - Kp (q - qd) - Kv (qdot^ - qd_dot).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mjforce.plugins import ControlInput, Controller, ControllerContext, Kernel, jit, part, per_joint, positive
from mjforce.plugins import signals as S


@dataclass(frozen=True)
class PDConfig:
    """Attributes: Kp (N m/rad), Kv (N m s/rad), each one number or one per joint."""

    Kp: float | tuple[float, ...] = 400.0
    Kv: float | tuple[float, ...] = 40.0

    def __post_init__(self) -> None:
        positive("Kp", self.Kp)
        positive("Kv", self.Kv)


class JointPD(Controller):
    """Joint PD with gravity compensation (free motion)."""

    Config = PDConfig

    def __init__(self, config: PDConfig, context: ControllerContext) -> None:
        super().__init__(config, context)
        self.Kp = per_joint("Kp", config.Kp, context.n)
        self.Kv = per_joint("Kv", config.Kv, context.n)

    def reset(self) -> None:
        pass

    def update(self, u: ControlInput) -> np.ndarray:
        g = self.context.dynamics.gravity(u.q)
        return g - self.Kp * (u.q - u.ref.qd) - self.Kv * (u.qdot - u.ref.qd_dot)

    def kernel(self) -> Kernel:
        """params: [Kp (n), Kv (n)]; no state."""
        return Kernel(_pd_step, np.concatenate([self.Kp, self.Kv]), np.zeros(0), frozenset({"g"}))


@jit
def _pd_step(bus: np.ndarray, L: np.ndarray, params: np.ndarray, state: np.ndarray) -> None:
    n = L[S.N_JOINTS]
    q, qdot, g, tau = (
        part(bus, L, S.Q_MEAS, n),
        part(bus, L, S.QDOT_HAT, n),
        part(bus, L, S.G, n),
        part(bus, L, S.TAU, n),
    )
    qd, qd_dot = part(bus, L, S.QD, n), part(bus, L, S.QD_DOT, n)
    for j in range(n):
        tau[j] = g[j] - params[j] * (q[j] - qd[j]) - params[n + j] * (qdot[j] - qd_dot[j])
