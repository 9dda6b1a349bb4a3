"""The damping limit: joint gains that a light joint can bear at the control rate.

A velocity feedback Kv applied once per control period T is stable on a joint of inertia I only
for Kv T / I < 2 (the sampled loop's Nyquist mode grows past it), and through a
differentiator's velocity estimate for far less. Gains that suit a robot's heavy joints can
break its light wrist joints: the xArm7's joint 7 has 1.4e-4 kg m^2 of its own inertia, so
Kv = 10 N m s/rad at T = 0.1 ms gives Kv T / I = 7.1.

With a damping limit kappa > 0, each joint j whose Kv_j T / I_j exceeds kappa has its gains
scaled down together by

    s_j = min(1, kappa I_j / (Kv_j T)),    I_j = H_jj(q = 0)

(the joint's own inertia at the model's zero posture, nearly posture-free for the distal joints
this touches), so that it keeps the heavy joints' ratios (Kp/Kv, Ki/Kp) at the largest gains its
inertia allows. kappa = 0 keeps the gains as given (every law's default).
"""

from __future__ import annotations

import numpy as np

from mjforce.plugins import ControllerContext


def check_damping_limit(value: object) -> None:
    """ValueError unless value is a number in [0, 2) (0: off)."""
    if isinstance(value, bool) or not isinstance(value, int | float) or not 0 <= value < 2:
        raise ValueError(f"damping_limit must be >= 0 and < 2 (0 = off), got {value!r}")


def damping_scale(Kv: np.ndarray, context: ControllerContext, kappa: float) -> np.ndarray:
    """Each joint's factor s_j for the velocity gains Kv (N m s/rad, one per joint); ones if kappa
    is 0 (module docstring)."""
    if kappa <= 0:
        return np.ones(context.n)
    inertia = np.diag(context.dynamics.mass_matrix(np.zeros(context.n)))
    return np.minimum(1.0, kappa * inertia / (np.asarray(Kv, dtype=float) * context.dt))
