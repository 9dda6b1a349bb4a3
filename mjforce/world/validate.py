"""Pinocchio against MuJoCo on random states: the check behind ``mjforce validate-model``.

For each state (q, qdot) drawn uniformly (q in [-pi, pi] rad, qdot in
[-3, 3] rad/s), it compares Pinocchio's H(q) with mj_fullM, C qdot + g with
qfrc_bias, g alone with qfrc_bias at qdot = 0, and the tip Jacobian with
mj_jacSite. Errors are relative to the largest entry of MuJoCo's value.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from mjforce.world.model import Robot

TOLERANCE = 1e-9  #: largest relative disagreement accepted


def relative_error(a: np.ndarray, b: np.ndarray) -> float:
    """max |a - b| / max |b| (b the reference; absolute where b is all zeros)."""
    scale = float(np.max(np.abs(b))) if np.size(b) else 0.0
    return float(np.max(np.abs(a - b))) / (scale if scale > 0 else 1.0)


@dataclass(frozen=True)
class Agreement:
    """Largest relative disagreements over the sampled states."""

    states: int
    H: float
    bias: float  #: C qdot + g
    gravity: float
    jacobian: float

    def worst(self) -> float:
        return max(self.H, self.bias, self.gravity, self.jacobian)

    def ok(self, tol: float = TOLERANCE) -> bool:
        return self.worst() <= tol


def compare(robot: Robot, states: int = 100, seed: int = 0) -> Agreement:
    m, dyn = robot.mj, robot.dynamics
    d = mujoco.MjData(m)
    rng = np.random.default_rng(seed)
    M = np.zeros((m.nv, m.nv))
    jac = np.zeros((3, m.nv))
    worst = dict(H=0.0, bias=0.0, gravity=0.0, jacobian=0.0)
    for _ in range(states):
        q = rng.uniform(-np.pi, np.pi, m.nq)
        v = rng.uniform(-3.0, 3.0, m.nv)
        d.qpos[:], d.qvel[:] = q, 0.0
        mujoco.mj_forward(m, d)
        worst["gravity"] = max(worst["gravity"], relative_error(dyn.gravity(q), d.qfrc_bias))
        d.qvel[:] = v
        mujoco.mj_forward(m, d)
        mujoco.mj_fullM(m, d, M)
        mujoco.mj_jacSite(m, d, jac, None, robot.tip_site)
        worst["H"] = max(worst["H"], relative_error(dyn.mass_matrix(q), M))
        worst["bias"] = max(worst["bias"], relative_error(dyn.bias(q, v), d.qfrc_bias))
        worst["jacobian"] = max(worst["jacobian"], relative_error(dyn.tip_jacobian(q), jac))
    return Agreement(states=states, **worst)
