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

from mjforce.kernel import jit

#: the kinds of surface the compiled loop knows (``Surface.kernel_params()[0]``)
CIRCLE = 0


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
        return g / math.sqrt(g @ g)

    def constraint_jacobian(self, x: np.ndarray, J: np.ndarray) -> np.ndarray:
        """J_phi(q) = J_phix J(q) (eq. 4), a 1 x n row, with J the task-space Jacobian."""
        return self.normal(x) @ J[: self.dim]

    @abstractmethod
    def kernel_params(self) -> np.ndarray:
        """[kind, parameters...] for ``unit_normal`` in compiled code."""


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
        object.__setattr__(self, "_c", np.asarray(self.centre, dtype=float))  # cached: used per step

    def phi(self, x: np.ndarray) -> float:
        d = np.asarray(x[:2], dtype=float) - self._c
        return float(d @ d - self.radius**2)

    def gradient(self, x: np.ndarray) -> np.ndarray:
        return 2.0 * (np.asarray(x[:2], dtype=float) - self._c)

    def distance(self, x: np.ndarray) -> float:
        return float(np.linalg.norm(np.asarray(x[:2], dtype=float) - self._c) - self.radius)

    def normal(self, x: np.ndarray) -> np.ndarray:
        d = x[:2] - self._c  # the gradient 2 (x - c), normalised
        return d / math.sqrt(d @ d)

    def kernel_params(self) -> np.ndarray:
        return np.array([CIRCLE, *self.centre, self.radius], dtype=float)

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


@jit
def unit_normal(surface: np.ndarray, x: np.ndarray, out: np.ndarray) -> None:
    """J_phix at x into out, for a surface given by its ``kernel_params()`` (compiled loop)."""
    if surface[0] == CIRCLE:  # the gradient 2 (x - c), normalised
        d0, d1 = x[0] - surface[1], x[1] - surface[2]
        r = math.sqrt(d0 * d0 + d1 * d1)
        out[0], out[1] = d0 / r, d1 / r
    else:
        out[:] = np.nan


@dataclass(frozen=True)
class Arc:
    """A circular arc parametrised by arc length s in [0, length] (m)."""

    circle: Circle
    angle0: float  #: polar angle at s = 0, rad
    sweep: float  #: signed angle swept, rad (> 0 counter-clockwise)

    @property
    def length(self) -> float:
        return abs(self.sweep) * self.circle.radius

    def _theta(self, s: np.ndarray | float) -> np.ndarray:
        return self.angle0 + np.copysign(np.asarray(s, dtype=float) / self.circle.radius, self.sweep)

    def point(self, s: np.ndarray | float) -> np.ndarray:
        """Position at arc length s (one value or an array), m: shape (..., 2)."""
        th = self._theta(s)
        return self.circle._c + self.circle.radius * np.stack([np.cos(th), np.sin(th)], axis=-1)

    def kinematics(self, s: np.ndarray, sd: np.ndarray, sdd: np.ndarray) -> tuple[np.ndarray, ...]:
        """Position, velocity and acceleration (..., 2) of points moving with s(t), sdot, sddot."""
        r, sgn = self.circle.radius, math.copysign(1.0, self.sweep)
        th = self._theta(s)
        radial = np.stack([np.cos(th), np.sin(th)], axis=-1)
        tangent = np.stack([-np.sin(th), np.cos(th)], axis=-1)
        w = (sgn * np.asarray(sd) / r)[..., None]  # angular rate
        wd = (sgn * np.asarray(sdd) / r)[..., None]  # angular acceleration
        return self.circle._c + r * radial, r * w * tangent, r * wd * tangent - r * w * w * radial
