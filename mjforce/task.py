"""The task: where the tip should be, and how hard it should press, at every instant.

A task turns time into a ``Reference`` (qd, qd_dot, qd_ddot, xd, lambda_d).
Two kinds:

- ``SurfaceTask``: the tip slides along the surface's arc from a start to an
  end point in tf seconds (paper Section 4), pressing with a force profile.
- ``FreeTask``: the tip moves along a straight line in free space, no force.

Time law (the paper gives none; our choice): the quintic "minimum-jerk"
s(t)/S = 10 u^3 - 15 u^4 + 6 u^5, u = t / tf, which starts and ends at rest
with zero acceleration, so the reference has no step in velocity or
acceleration; held at the end point after tf.

Joint references come from the closed-form inverse kinematics of the planar
two-link arm, elbow up by default (q2 < 0: the elbow above the line from the
base to the tip, away from the surface below), then qd_dot = J^-1 xd_dot and
qd_ddot = J^-1 (xd_ddot - Jdot qd_dot).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

from mjforce.controller import Reference
from mjforce.dynamics import Dynamics
from mjforce.surface import Arc


def quintic(t: float, tf: float) -> tuple[float, float, float]:
    """Normalised minimum-jerk law: (s, sdot, sddot) with s going 0 -> 1 over [0, tf]."""
    if t <= 0:
        return 0.0, 0.0, 0.0
    if t >= tf:
        return 1.0, 0.0, 0.0
    u = t / tf
    s = u**3 * (10 - 15 * u + 6 * u * u)
    sd = 30 * u**2 * (1 - u) ** 2 / tf
    sdd = 60 * u * (1 - u) * (1 - 2 * u) / tf**2
    return s, sd, sdd


@dataclass(frozen=True)
class ForceProfile:
    """lambda_d(t), N.

    Attributes:
        kind: "paper" (eq. 36), "constant", or "table" (piecewise linear through points).
        tf_s: the task time for eq. (36), s.
        value_N: the constant force.
        table: (t_s, force_N) points, times increasing; held outside their range.
    """

    kind: str = "paper"
    tf_s: float = 10.0
    value_N: float = 20.0
    table: tuple[tuple[float, float], ...] = ()

    def __call__(self, t: float) -> float:
        if self.kind == "paper":  # eq. (36), held at its tf value after tf
            u = min(t, self.tf_s) / self.tf_s
            return 20.0 + 40.0 * math.cos(0.8 * math.pi * u) * math.sin(1.6 * math.pi * u)
        if self.kind == "constant":
            return self.value_N
        ts, fs = zip(*self.table, strict=True)
        return float(np.interp(t, ts, fs))


class TwoLinkIK:
    """Closed-form inverse kinematics of the planar two-link arm in the model."""

    def __init__(self, dyn: Dynamics, elbow: str = "up") -> None:
        if dyn.n != 2:
            raise ValueError(f"closed-form IK is for the planar two-link arm; the model has {dyn.n} joints")
        if elbow not in ("up", "down"):
            raise ValueError(f"elbow must be 'up' or 'down', got {elbow!r}")
        self.dyn = dyn
        # link lengths from the model: the tip at q = (0, 0) is at l1 + l2 along x,
        # the second joint at l1
        pts = dyn.joint_positions(np.zeros(2))
        self.l1 = float(np.linalg.norm(pts[1] - pts[0]))
        self.l2 = float(np.linalg.norm(pts[2] - pts[1]))
        self.base = pts[0][:2].copy()
        self.sign = -1.0 if elbow == "up" else 1.0

    def reachable(self, x: np.ndarray) -> bool:
        r = float(np.linalg.norm(np.asarray(x) - self.base))
        return abs(self.l1 - self.l2) <= r <= self.l1 + self.l2

    def position(self, x: np.ndarray) -> np.ndarray:
        px, py = np.asarray(x, dtype=float) - self.base
        c2 = (px * px + py * py - self.l1**2 - self.l2**2) / (2 * self.l1 * self.l2)
        if abs(c2) > 1:
            raise ValueError(f"point {tuple(map(float, x))} is out of the arm's reach")
        q2 = self.sign * math.acos(c2)
        q1 = math.atan2(py, px) - math.atan2(self.l2 * math.sin(q2), self.l1 + self.l2 * math.cos(q2))
        return np.array([q1, q2])

    def solve(self, x: np.ndarray, xd: np.ndarray, xdd: np.ndarray) -> tuple[np.ndarray, ...]:
        """qd, qd_dot, qd_ddot for a task-space position, velocity, acceleration."""
        q = self.position(x)
        J = self.dyn.tip_jacobian(q)[:2]
        qd = np.linalg.solve(J, xd)
        qdd = np.linalg.solve(J, xdd - self.dyn.tip_jdot_qdot(q, qd)[:2])
        return q, qd, qdd


class Task(ABC):
    """A reference generator."""

    #: True if the task presses on the surface (the hybrid controller's kind of task)
    in_contact: bool = False

    @abstractmethod
    def reference(self, t: float) -> Reference:
        """The references at time t, s."""

    @abstractmethod
    def path(self, points: int = 200) -> np.ndarray:
        """The planned tip path as points x 2 positions, m (for drawing)."""


class SurfaceTask(Task):
    """Slide along ``arc`` in tf seconds with the quintic law, pressing with ``force``."""

    in_contact = True

    def __init__(self, arc: Arc, tf_s: float, force: ForceProfile, ik: TwoLinkIK) -> None:
        self.arc, self.tf, self.force, self.ik = arc, tf_s, force, ik

    def reference(self, t: float) -> Reference:
        s, sd, sdd = quintic(t, self.tf)
        S = self.arc.length
        x, xd, xdd = self.arc.kinematics(s * S, sd * S, sdd * S)
        q, qd, qdd = self.ik.solve(x, xd, xdd)
        return Reference(qd=q, qd_dot=qd, qd_ddot=qdd, xd=x, force_N=self.force(t))

    def path(self, points: int = 200) -> np.ndarray:
        return np.array([self.arc.point(s) for s in np.linspace(0.0, self.arc.length, points)])


class FreeTask(Task):
    """A straight line from start to end in free space, no contact force."""

    def __init__(self, start: np.ndarray, end: np.ndarray, tf_s: float, ik: TwoLinkIK) -> None:
        self.start = np.asarray(start, dtype=float)
        self.end = np.asarray(end, dtype=float)
        self.tf, self.ik = tf_s, ik

    def reference(self, t: float) -> Reference:
        s, sd, sdd = quintic(t, self.tf)
        d = self.end - self.start
        q, qd, qdd = self.ik.solve(self.start + s * d, sd * d, sdd * d)
        return Reference(qd=q, qd_dot=qd, qd_ddot=qdd, xd=self.start + s * d, force_N=0.0)

    def path(self, points: int = 200) -> np.ndarray:
        return self.start + np.linspace(0.0, 1.0, points)[:, None] * (self.end - self.start)
