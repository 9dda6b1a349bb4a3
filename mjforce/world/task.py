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
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from mjforce.world.dynamics import Dynamics
from mjforce.world.ik import PathIK
from mjforce.world.surface import Arc, Curve, Line, Surface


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
        kind: "paper" (eq. 36), "constant", "table" (piecewise linear through points), "step"
            (value_N, then value_N + step_N from step_at_s on) or "chirp" (value_N plus a sine
            swept exponentially from chirp_f0_Hz to chirp_f1_Hz: ``chirp``).
        tf_s: the task time for eq. (36), s.
        value_N: the constant force, and the step's and the chirp's base, N.
        table: (t_s, force_N) points, times increasing; held outside their range.
        step_N: the step's size, N.
        step_at_s: when the step comes, s.
        chirp_amplitude_N: the sweep's amplitude, N.
        chirp_f0_Hz, chirp_f1_Hz: the sweep's first and last frequency, Hz.
        chirp_start_s, chirp_duration_s: when the sweep starts and how long it lasts, s.
    """

    kind: str = "paper"
    tf_s: float = 10.0
    value_N: float = 20.0
    table: tuple[tuple[float, float], ...] = ()
    step_N: float = 10.0
    step_at_s: float = 2.0
    chirp_amplitude_N: float = 2.0
    chirp_f0_Hz: float = 0.5
    chirp_f1_Hz: float = 50.0
    chirp_start_s: float = 1.0
    chirp_duration_s: float = 8.0

    def __call__(self, t: np.ndarray | float) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        if self.kind == "paper":  # eq. (36), held at its tf value after tf
            u = np.minimum(t, self.tf_s) / self.tf_s
            return 20.0 + 40.0 * np.cos(0.8 * np.pi * u) * np.sin(1.6 * np.pi * u)
        if self.kind == "constant":
            return np.full(t.shape, self.value_N)
        if self.kind == "step":
            return np.where(t >= self.step_at_s, self.value_N + self.step_N, self.value_N)
        if self.kind == "chirp":
            return self.value_N + self.chirp_amplitude_N * self.chirp(t)
        ts, fs = zip(*self.table, strict=True)
        return np.interp(t, ts, fs)

    def chirp(self, t: np.ndarray) -> np.ndarray:
        """The unit sweep: sin(phi(tau)), tau = t - chirp_start_s in [0, T], with the frequency
        phi'/(2 pi) = f0 (f1/f0)^(tau/T), so that every octave gets the same time (an exponential
        sweep), tapered by a half cosine over its first and last 5 % (no jump in lambda_d to
        excite the loop outside the band); 0 outside the sweep."""
        T, f0, f1 = self.chirp_duration_s, self.chirp_f0_Hz, self.chirp_f1_Hz
        tau = np.asarray(t, dtype=float) - self.chirp_start_s
        inside = (tau >= 0.0) & (tau <= T)
        u = np.clip(tau, 0.0, T) / T
        rate = math.log(f1 / f0)
        phase = 2.0 * math.pi * f0 * T / rate * np.expm1(rate * u)
        edge = CHIRP_TAPER
        taper = np.where(u < edge, 0.5 - 0.5 * np.cos(np.pi * u / edge),
                         np.where(u > 1.0 - edge, 0.5 - 0.5 * np.cos(np.pi * (1.0 - u) / edge), 1.0))  # fmt: skip
        return np.where(inside, taper * np.sin(phase), 0.0)


#: the share of a chirp's duration tapered at each end
CHIRP_TAPER = 0.05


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


def at_speed(t: np.ndarray, distance_m: float, speed_m_s: float, blend_s: float) -> tuple[np.ndarray, ...]:
    """(s, sdot, sddot): 0 -> distance at a constant speed, reached and left by half-cosine blends
    of blend_s seconds (so the acceleration is continuous); it takes distance / speed + blend_s
    seconds, held outside."""
    t = np.asarray(t, dtype=float)
    v, tb = speed_m_s, blend_s
    T = distance_m / v + tb
    w = np.pi / tb

    def up(u: np.ndarray) -> tuple[np.ndarray, ...]:  # the first blend, from rest, u in [0, tb]
        return v * (u / 2 - np.sin(w * u) / (2 * w)), v * (1 - np.cos(w * u)) / 2, v * w * np.sin(w * u) / 2

    tc = np.clip(t, 0.0, T)
    s0, v0, a0 = up(np.minimum(tc, tb))
    s1, v1, a1 = up(np.clip(T - tc, 0.0, tb))
    mid = (tc > tb) & (tc < T - tb)
    s = np.where(tc <= tb, s0, np.where(mid, v * tb / 2 + v * (tc - tb), distance_m - s1))
    sd = np.where(tc <= tb, v0, np.where(mid, v, v1))
    sdd = np.where(tc <= tb, a0, np.where(mid, 0.0, -a1))
    outside = (t <= 0) | (t >= T)
    return s, np.where(outside, 0.0, sd), np.where(outside, 0.0, sdd)


class ContactTask(Task):
    """A whole task on a surface the plan may not know: approach, contact, slide, retract.

    The plan runs on the plan's surface (a freeform surface's nominal, or the known one). Its
    time law, fixed ahead (the loop's sources stage switches on what it finds,
    ``mjforce.engine.phases``):

    1. approach, [0, t_slide]: from ``approach_m`` outside the plan's surface along its normal at
       the start point, towards it and on to ``approach_m`` inside, at ``speed_m_s`` (half-cosine
       blends of BLEND_S at both ends): the guarded move, which meets the true surface anywhere
       within +-approach_m of the plan's;
    2. slide, [t_slide, t_retract]: the path on the plan's surface with the quintic law over
       tf_s, pressing with ``force`` (its time from t_slide). Once in contact, the sources stage
       moves the joint reference along the plan's normal to the tip's depth every step, so the
       plan's own depth does not matter; on the plan's surface, that move stays small (the
       surface's deviation from the plan), as a first-order move must;
    3. retract, from t_retract: out along the normal at the end point by ``retract_m`` at the
       same speed (from where the tip was: the sources stage keeps the last move); held after.

    lambda_d is the force profile until t_retract, 0 after; the sources stage holds it at 0
    until contact is detected, then ramps it up. The joints come from the closed form (the
    planar arm) or from the inverse kinematics computed ahead along each of the three parts.
    """

    in_contact = True
    BLEND_S = 0.1  #: s, the approach's and retract's speed-up and slow-down

    def __init__(self, arc: Arc | Curve, surface: Surface, tf_s: float, force: ForceProfile,
                 ik: TwoLinkIK | Callable[[Curve, np.ndarray | None, np.ndarray | None], PathIK], approach_m: float,
                 speed_m_s: float,
                 retract_m: float) -> None:  # fmt: skip
        self.arc, self.tf, self.force, self.a = arc, tf_s, force, approach_m
        self.speed, self.retract = speed_m_s, retract_m
        d = surface.dim
        p0, p1 = arc.point(0.0)[:d], arc.point(arc.length)[:d]
        self.n0, self.n1 = surface.normal(p0), surface.normal(p1)
        self.surface = surface
        self.t_slide = 2 * approach_m / speed_m_s + self.BLEND_S if approach_m > 0 else 0.0
        self.t_retract = self.t_slide + tf_s
        self.t_end = self.t_retract + retract_m / speed_m_s + self.BLEND_S
        self.start = p0 + approach_m * self.n0
        self.closed_form = isinstance(ik, TwoLinkIK)
        if self.closed_form:
            self.ik = ik
        else:  # the three parts' inverse kinematics, each from where the last left off (the tool's
            # heading along the path where the part runs along the normal)
            t0 = arc.kinematics(np.array([0.0]), np.ones(1), np.zeros(1))[1][0]
            t1 = arc.kinematics(np.array([arc.length]), np.ones(1), np.zeros(1))[1][0]
            self.ik_down = ik(Line(self.start, p0 - approach_m * self.n0), None, t0)
            self.ik_slide = ik(arc, self.ik_down.q_samples[len(self.ik_down.q_samples) // 2], None)
            self.ik_up = ik(Line(p1, p1 + retract_m * self.n1), self.ik_slide.q_samples[-1], t1)

    def table(self, t: np.ndarray) -> ReferenceTable:
        t = np.asarray(t, dtype=float)
        a, n = len(t), self.surface.dim
        x, xd, xdd = (np.zeros((a, n)) for _ in range(3))
        parts = (t < self.t_slide, (t >= self.t_slide) & (t < self.t_retract), t >= self.t_retract)
        s0, v0, a0 = at_speed(t, 2 * self.a, self.speed, self.BLEND_S)
        S = self.arc.length
        u, ud, udd = quintic(t - self.t_slide, self.tf)
        s2, v2, a2 = at_speed(t - self.t_retract, self.retract, self.speed, self.BLEND_S)
        laws = ((s0, v0, a0), (u * S, ud * S, udd * S), (s2, v2, a2))
        q = np.zeros((a, self.n_joints)) if not self.closed_form else None
        qd = np.zeros_like(q) if q is not None else None
        qdd = np.zeros_like(q) if q is not None else None
        for i, (mask, (s, sd, sdd)) in enumerate(zip(parts, laws, strict=True)):
            if not mask.any():
                continue
            s, sd, sdd = s[mask], sd[mask], sdd[mask]
            if i == 0:
                p, v, acc = self.start - s[:, None] * self.n0, -sd[:, None] * self.n0, -sdd[:, None] * self.n0
            elif i == 1:
                p, v, acc = (z[..., :n] for z in self.arc.kinematics(s, sd, sdd))
            else:
                base = self.arc.point(S)[:n]
                p, v, acc = base + s[:, None] * self.n1, sd[:, None] * self.n1, sdd[:, None] * self.n1
            x[mask], xd[mask], xdd[mask] = p, v, acc
            if q is not None:
                q[mask], qd[mask], qdd[mask] = (self.ik_down, self.ik_slide, self.ik_up)[i].along(s, sd, sdd)
        if self.closed_form:
            q, qd, qdd = self.ik.solve(x, xd, xdd)
        force = np.where(t < self.t_retract, self.force(t - self.t_slide), 0.0)
        return ReferenceTable(q, qd, qdd, x, force)

    @property
    def n_joints(self) -> int:
        return self.ik_down.dyn.n

    def path(self, points: int = 200) -> np.ndarray:
        return self.table(np.linspace(0.0, self.t_end, points)).xd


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
