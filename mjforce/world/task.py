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

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

from mjforce.world.dynamics import Dynamics
from mjforce.world.ik import PathIK
from mjforce.world.surface import Arc, Curve


@dataclass(frozen=True)
class Reference:
    """The task's references at one instant (SI).

    Attributes:
        qd, qd_dot, qd_ddot: desired joint position (rad), velocity, acceleration.
        xd: desired tip position in task space, m.
        force_N: desired contact force lambda_d, N (0 in free motion).
    """

    qd: np.ndarray
    qd_dot: np.ndarray
    qd_ddot: np.ndarray
    xd: np.ndarray
    force_N: float


def quintic(t: np.ndarray | float, tf: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Normalised minimum-jerk law: (s, sdot, sddot) with s going 0 -> 1 over [0, tf], held outside."""
    u = np.clip(np.asarray(t, dtype=float) / tf, 0.0, 1.0)
    inside = (u > 0) & (u < 1)
    s = u**3 * (10 - 15 * u + 6 * u * u)
    sd = np.where(inside, 30 * u**2 * (1 - u) ** 2 / tf, 0.0)
    sdd = np.where(inside, 60 * u * (1 - u) * (1 - 2 * u) / (tf * tf), 0.0)  # tf**2 raises past 1e154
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

    def __call__(self, t: np.ndarray | float) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        if self.kind == "paper":  # eq. (36), held at its tf value after tf
            u = np.minimum(t, self.tf_s) / self.tf_s
            return 20.0 + 40.0 * np.cos(0.8 * np.pi * u) * np.sin(1.6 * np.pi * u)
        if self.kind == "constant":
            return np.full(t.shape, self.value_N)
        ts, fs = zip(*self.table, strict=True)
        return np.interp(t, ts, fs)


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
        if not np.allclose(pts[2][:2], self.base + np.array([self.l1 + self.l2, 0.0]), atol=1e-9):
            raise ValueError("closed-form IK needs both links along +x at q = 0 in the x-y plane")

    def reachable(self, x: np.ndarray) -> bool:
        r = float(np.linalg.norm(np.asarray(x) - self.base))
        return abs(self.l1 - self.l2) <= r <= self.l1 + self.l2

    def position(self, x: np.ndarray) -> np.ndarray:
        """Joint positions for tip positions x (..., 2), rad."""
        x = np.asarray(x, dtype=float)
        p = x - self.base
        c2 = (np.sum(p * p, axis=-1) - self.l1**2 - self.l2**2) / (2 * self.l1 * self.l2)
        if np.any(np.abs(c2) > 1):
            bad = np.reshape(x, (-1, 2))[np.argmax(np.abs(np.reshape(c2, -1)))]
            raise ValueError(f"point {tuple(map(float, bad))} is out of the arm's reach")
        q2 = self.sign * np.arccos(c2)
        q1 = np.arctan2(p[..., 1], p[..., 0]) - np.arctan2(self.l2 * np.sin(q2), self.l1 + self.l2 * np.cos(q2))
        return np.stack([q1, q2], axis=-1)

    def solve(self, x: np.ndarray, xd: np.ndarray, xdd: np.ndarray) -> tuple[np.ndarray, ...]:
        """qd, qd_dot, qd_ddot for task-space positions, velocities, accelerations (..., 2).

        With the planar Jacobian J = [[-l1 s1 - l2 s12, -l2 s12], [l1 c1 + l2 c12, l2 c12]]:
        qd_dot = J^-1 xd_dot, qd_ddot = J^-1 (xd_ddot - Jdot qd_dot).
        """
        q = self.position(x)
        l1, l2 = self.l1, self.l2
        s1, c1 = np.sin(q[..., 0]), np.cos(q[..., 0])
        s12, c12 = np.sin(q[..., 0] + q[..., 1]), np.cos(q[..., 0] + q[..., 1])
        a, b, c, d = -l1 * s1 - l2 * s12, -l2 * s12, l1 * c1 + l2 * c12, l2 * c12
        det = a * d - b * c

        def inv(v: np.ndarray) -> np.ndarray:
            return np.stack([(d * v[..., 0] - b * v[..., 1]) / det, (a * v[..., 1] - c * v[..., 0]) / det], -1)

        qd = inv(xd)
        w1, w12 = qd[..., 0], qd[..., 0] + qd[..., 1]
        jdot_qd = np.stack([-l1 * c1 * w1**2 - l2 * c12 * w12**2, -l1 * s1 * w1**2 - l2 * s12 * w12**2], -1)
        return q, qd, inv(xdd - jdot_qd)


@dataclass(frozen=True)
class ReferenceTable:
    """References at many instants: arrays with time along the first axis (SI)."""

    qd: np.ndarray
    qd_dot: np.ndarray
    qd_ddot: np.ndarray
    xd: np.ndarray
    force_N: np.ndarray

    def at(self, k: int) -> Reference:
        return Reference(self.qd[k], self.qd_dot[k], self.qd_ddot[k], self.xd[k], float(self.force_N[k]))


class Task(ABC):
    """A reference generator."""

    #: True if the task presses on the surface (the hybrid controller's kind of task)
    in_contact: bool = False

    @abstractmethod
    def table(self, t: np.ndarray) -> ReferenceTable:
        """The references at the instants t, s (computed once per run, vectorised)."""

    def reference(self, t: float) -> Reference:
        """The references at one instant t, s."""
        return self.table(np.array([t])).at(0)

    @abstractmethod
    def path(self, points: int = 200) -> np.ndarray:
        """The planned tip path as points x task dimension positions, m (for drawing)."""


class SurfaceTask(Task):
    """Slide along ``arc`` (the circle's arc, or any ``Curve`` on a 3-D surface) in tf seconds
    with the quintic law, pressing with ``force``; the joints from the closed form
    (``TwoLinkIK``) or from the path's inverse kinematics computed ahead (``PathIK``)."""

    in_contact = True

    def __init__(self, arc: Arc | Curve, tf_s: float, force: ForceProfile, ik: TwoLinkIK | PathIK) -> None:
        self.arc, self.tf, self.force, self.ik = arc, tf_s, force, ik

    def table(self, t: np.ndarray) -> ReferenceTable:
        s, sd, sdd = quintic(t, self.tf)
        S = self.arc.length
        x, xd, xdd = self.arc.kinematics(s * S, sd * S, sdd * S)
        if isinstance(self.ik, PathIK):
            q, qd, qdd = self.ik.along(s * S, sd * S, sdd * S)
        else:
            q, qd, qdd = self.ik.solve(x, xd, xdd)
        return ReferenceTable(q, qd, qdd, x, self.force(t))

    def path(self, points: int = 200) -> np.ndarray:
        return self.arc.point(np.linspace(0.0, self.arc.length, points))


class FreeTask(Task):
    """A straight line from start to end in free space, no contact force."""

    def __init__(self, start: np.ndarray, end: np.ndarray, tf_s: float, ik: TwoLinkIK) -> None:
        self.start = np.asarray(start, dtype=float)
        self.end = np.asarray(end, dtype=float)
        self.tf, self.ik = tf_s, ik

    def table(self, t: np.ndarray) -> ReferenceTable:
        s, sd, sdd = quintic(t, self.tf)
        d = self.end - self.start
        x = self.start + s[:, None] * d
        q, qd, qdd = self.ik.solve(x, sd[:, None] * d, sdd[:, None] * d)
        return ReferenceTable(q, qd, qdd, x, np.zeros(len(t)))

    def path(self, points: int = 200) -> np.ndarray:
        return self.start + np.linspace(0.0, 1.0, points)[:, None] * (self.end - self.start)
