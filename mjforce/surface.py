"""The rigid surface the tip slides on, phi(x) = 0 in task space (paper eqs. 2-4, 35).

Task space is the plane of the arm, x = (x, y) in metres. phi > 0 outside the
surface; its unit gradient J_phix (a row, ||J_phix|| = 1 as the paper
normalises it) is the outward normal, and J_phi(q) = J_phix J(q) (eq. 4).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np


class Surface(ABC):
    """A smooth curve phi(x) = 0 in the task plane."""

    dim: int = 2

    @abstractmethod
    def phi(self, x: np.ndarray) -> float:
        """Constraint value (m^2 for the circle); > 0 outside."""

    @abstractmethod
    def gradient(self, x: np.ndarray) -> np.ndarray:
        """d phi / d x at x."""

    @abstractmethod
    def closest_point(self, x: np.ndarray) -> np.ndarray:
        """The point of the surface nearest to x, m."""

    @abstractmethod
    def distance(self, x: np.ndarray) -> float:
        """Signed distance from the surface, m; > 0 outside."""

    def normal(self, x: np.ndarray) -> np.ndarray:
        """J_phix: the unit outward normal at x (the normalised gradient)."""
        g = self.gradient(x)
        return g / np.linalg.norm(g)

    def constraint_jacobian(self, x: np.ndarray, J: np.ndarray) -> np.ndarray:
        """J_phi(q) = J_phix J(q) (eq. 4), a 1 x n row, with J the task-space Jacobian."""
        return self.normal(x) @ J[: self.dim]


@dataclass(frozen=True)
class Circle(Surface):
    """phi(x) = (x - h)^2 + (y - k)^2 - r^2 (eq. 35).

    Attributes:
        centre: (h, k), m.
        radius: r, m.
    """

    centre: tuple[float, float]
    radius: float

    def __post_init__(self) -> None:
        if not self.radius > 0 or not math.isfinite(self.radius):
            raise ValueError(f"radius must be a positive number of metres, got {self.radius}")

    @property
    def _c(self) -> np.ndarray:
        return np.asarray(self.centre, dtype=float)

    def phi(self, x: np.ndarray) -> float:
        d = np.asarray(x[:2], dtype=float) - self._c
        return float(d @ d - self.radius**2)

    def gradient(self, x: np.ndarray) -> np.ndarray:
        return 2.0 * (np.asarray(x[:2], dtype=float) - self._c)

    def distance(self, x: np.ndarray) -> float:
        return float(np.linalg.norm(np.asarray(x[:2], dtype=float) - self._c) - self.radius)

    def closest_point(self, x: np.ndarray) -> np.ndarray:
        d = np.asarray(x[:2], dtype=float) - self._c
        nd = np.linalg.norm(d)
        if nd == 0.0:
            raise ValueError("the centre of a circle has no unique closest point")
        return self._c + self.radius * d / nd

    def angle(self, x: np.ndarray) -> float:
        """Polar angle of x about the centre, rad."""
        d = np.asarray(x[:2], dtype=float) - self._c
        return math.atan2(d[1], d[0])

    def arc(self, start: np.ndarray, end: np.ndarray, tol: float = 1e-6) -> Arc:
        """The shorter arc from start to end, both on the circle within tol metres."""
        for name, p in (("start", start), ("end", end)):
            if abs(self.distance(p)) > tol:
                raise ValueError(
                    f"path {name} point {tuple(map(float, p))} is {self.distance(p):+.3g} m from the surface, not on it"
                )
        a0, a1 = self.angle(start), self.angle(end)
        sweep = (a1 - a0 + math.pi) % (2 * math.pi) - math.pi  # shorter way round
        return Arc(self, a0, sweep)


@dataclass(frozen=True)
class Arc:
    """A circular arc parametrised by arc length s in [0, length] (m)."""

    circle: Circle
    angle0: float  #: polar angle at s = 0, rad
    sweep: float  #: signed angle swept, rad (> 0 counter-clockwise)

    @property
    def length(self) -> float:
        return abs(self.sweep) * self.circle.radius

    def _theta(self, s: float) -> float:
        return self.angle0 + math.copysign(s / self.circle.radius, self.sweep)

    def point(self, s: float) -> np.ndarray:
        """Position at arc length s, m."""
        th = self._theta(s)
        return self.circle._c + self.circle.radius * np.array([math.cos(th), math.sin(th)])

    def kinematics(self, s: float, sd: float, sdd: float) -> tuple[np.ndarray, ...]:
        """Position, velocity and acceleration of a point moving with s(t), sdot, sddot."""
        r, sgn = self.circle.radius, math.copysign(1.0, self.sweep)
        th = self._theta(s)
        c, si = math.cos(th), math.sin(th)
        w, wd = sgn * sd / r, sgn * sdd / r  # angular rate and acceleration
        p = self.circle._c + r * np.array([c, si])
        v = r * w * np.array([-si, c])
        a = r * wd * np.array([-si, c]) - r * w * w * np.array([c, si])
        return p, v, a
