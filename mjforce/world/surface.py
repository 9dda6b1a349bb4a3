"""The rigid surface the tip slides on, phi(x) = 0 in task space (paper eqs. 2-4, 35).

phi > 0 outside the surface; its unit gradient J_phix (a row, ||J_phix|| = 1
as the paper normalises it) is the outward normal, and J_phi(q) = J_phix J(q)
(eq. 4). The paper's ``Circle`` lives in the arm's plane, x = (x, y) m; the
``Plane``, ``Sphere`` and ``Cylinder`` in 3-D space, x = (x, y, z) m, with phi
their signed distance. Each gives a path between two of its points (a
circular arc, a straight line, a great-circle arc, a helix: the shortest way
on the surface), parametrised by arc length, and the MuJoCo geom that makes it
rigid for a tip sphere of a given radius (``geom``: the geom lies one tip
radius inside, so that the tip *point* is on phi = 0 when the sphere touches).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

from mjforce.compiled.kernel import jit
from mjforce.world import height

#: the kinds of surface the compiled loop knows (``Surface.kernel_params()[0]``; the freeform
#: ones, a height over a base, are ``mjforce.world.height``'s WAVE and HEIGHTFIELD)
CIRCLE, PLANE, SPHERE, CYLINDER = 0, 1, 2, 3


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

    def distances(self, x: np.ndarray) -> np.ndarray:
        """``distance`` of each row of x (points x task dimension), m."""
        return np.array([self.distance(p) for p in np.asarray(x, dtype=float)])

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

    def wireframe(self) -> list[np.ndarray]:
        """Line strips (each k x 3, m) that draw the surface (figures and recordings)."""
        return []

    def curvature_term(self, x: np.ndarray, v: np.ndarray) -> float:
        """v^T (d n / d x) v for a tangent velocity v at x (1/m times (m/s)^2): what the
        surface's bending adds to the second derivative of the distance (``mjforce.world.rigid``)."""
        raise NotImplementedError

    @abstractmethod
    def path(self, start: np.ndarray, end: np.ndarray, tol: float = 1e-6) -> Arc | Curve:
        """The shortest path on the surface from start to end (both on it within tol m); a
        ValueError naming "start" or "end" if one is not on it."""

    def check_on(self, name: str, p: np.ndarray, tol: float = 1e-6) -> None:
        """ValueError unless p is on the surface within tol metres."""
        if abs(self.distance(p)) > tol:
            raise ValueError(
                f"path {name} point {tuple(map(float, p))} is {self.distance(p):+.3g} m from the surface, not on it"
            )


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

    def distances(self, x: np.ndarray) -> np.ndarray:
        return np.linalg.norm(np.asarray(x, dtype=float)[:, :2] - self._c, axis=1) - self.radius

    def normal(self, x: np.ndarray) -> np.ndarray:
        d = x[:2] - self._c  # the gradient 2 (x - c), normalised
        return d / math.sqrt(d @ d)

    def kernel_params(self) -> np.ndarray:
        return np.array([CIRCLE, *self.centre, self.radius], dtype=float)

    def curvature_term(self, x: np.ndarray, v: np.ndarray) -> float:
        return float(v[:2] @ v[:2]) / self.radius

    def wireframe(self) -> list[np.ndarray]:
        th = np.linspace(0, 2 * np.pi, 361)
        xy = self._c + self.radius * np.column_stack([np.cos(th), np.sin(th)])
        return [np.column_stack([xy, np.zeros(len(th))])]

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

    def path(self, start: np.ndarray, end: np.ndarray, tol: float = 1e-6) -> Arc:
        """The shorter arc from start to end, both on the circle within tol metres."""
        for name, p in (("start", start), ("end", end)):
            self.check_on(name, p, tol)
        a0, a1 = self.angle(start), self.angle(end)
        sweep = (a1 - a0 + math.pi) % (2 * math.pi) - math.pi  # shorter way round
        return Arc(self, a0, sweep)


@jit
def unit_normal(surface: np.ndarray, x: np.ndarray, out: np.ndarray) -> None:
    """J_phix at x into out, for a surface given by its ``kernel_params()`` (compiled loop)."""
    kind = surface[0]
    if kind == CIRCLE:  # the gradient 2 (x - c), normalised
        d0, d1 = x[0] - surface[1], x[1] - surface[2]
        r = math.sqrt(d0 * d0 + d1 * d1)
        out[0], out[1] = d0 / r, d1 / r
    elif kind == PLANE:  # [kind, point (3), unit normal (3)]
        out[0], out[1], out[2] = surface[4], surface[5], surface[6]
    elif kind == SPHERE:  # [kind, centre (3), radius]: (x - c) / |x - c|
        d0, d1, d2 = x[0] - surface[1], x[1] - surface[2], x[2] - surface[3]
        r = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
        out[0], out[1], out[2] = d0 / r, d1 / r, d2 / r
    elif kind == CYLINDER:  # [kind, axis point (3), unit axis (3), radius]: x - c off the axis
        d0, d1, d2 = x[0] - surface[1], x[1] - surface[2], x[2] - surface[3]
        along = d0 * surface[4] + d1 * surface[5] + d2 * surface[6]
        d0, d1, d2 = d0 - along * surface[4], d1 - along * surface[5], d2 - along * surface[6]
        r = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
        out[0], out[1], out[2] = d0 / r, d1 / r, d2 / r
    elif kind == height.WAVE or kind == height.HEIGHTFIELD:  # at the surface's point nearest x
        height.closest(surface, x, np.empty(out.shape[0]), out)
    else:
        out[:] = np.nan


@jit
def signed_distance(surface: np.ndarray, x: np.ndarray) -> float:
    """The signed distance of x from a surface given by its ``kernel_params()``, m (> 0 outside;
    for the circle, |x - c| - r; compiled loop)."""
    kind = surface[0]
    if kind == CIRCLE:
        return math.sqrt((x[0] - surface[1]) ** 2 + (x[1] - surface[2]) ** 2) - surface[3]
    if kind == PLANE:
        return (x[0] - surface[1]) * surface[4] + (x[1] - surface[2]) * surface[5] + (x[2] - surface[3]) * surface[6]
    if kind == SPHERE:
        return math.sqrt((x[0] - surface[1]) ** 2 + (x[1] - surface[2]) ** 2 + (x[2] - surface[3]) ** 2) - surface[4]
    if kind == CYLINDER:
        d0, d1, d2 = x[0] - surface[1], x[1] - surface[2], x[2] - surface[3]
        along = d0 * surface[4] + d1 * surface[5] + d2 * surface[6]
        d0, d1, d2 = d0 - along * surface[4], d1 - along * surface[5], d2 - along * surface[6]
        return math.sqrt(d0 * d0 + d1 * d1 + d2 * d2) - surface[7]
    if kind == height.WAVE or kind == height.HEIGHTFIELD:
        d = x.shape[0]
        return height.closest(surface, x, np.empty(d), np.empty(d))
    return np.nan


@jit
def distance_normal(surface: np.ndarray, x: np.ndarray, normal: np.ndarray) -> float:
    """``signed_distance`` of x, and J_phix at x into ``normal`` (``unit_normal``), in one: a
    freeform surface's nearest point is found once for both (compiled loop)."""
    if surface[0] == height.WAVE or surface[0] == height.HEIGHTFIELD:
        return height.closest(surface, x, np.empty(normal.shape[0]), normal)
    unit_normal(surface, x, normal)
    return signed_distance(surface, x)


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


# -- 3-D surfaces ----------------------------------------------------------------------------------


def _unit(v: np.ndarray | tuple[float, ...], what: str) -> np.ndarray:
    v = np.asarray(v, dtype=float)
    n = float(np.linalg.norm(v))
    if v.shape != (3,) or not math.isfinite(n) or n == 0.0:
        raise ValueError(f"{what} must be a non-zero 3-vector, got {tuple(v.tolist())}")
    return v / n


def _basis(n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors normal to n and to each other."""
    a = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    u = np.cross(n, a)
    u /= np.linalg.norm(u)
    return u, np.cross(n, u)


def quat_z_to(v: np.ndarray) -> np.ndarray:
    """The unit quaternion (w, x, y, z) turning +z onto the unit vector v (MuJoCo's order)."""
    z = np.array([0.0, 0.0, 1.0])
    c = float(z @ v)
    if c < -1.0 + 1e-12:
        return np.array([0.0, 1.0, 0.0, 0.0])
    axis = np.cross(z, v)
    q = np.array([1.0 + c, *axis])
    return q / np.linalg.norm(q)


@dataclass(frozen=True)
class Geom:
    """A MuJoCo geom, as ``MjSpec`` takes it: type name, size, position (m), quaternion."""

    type: str
    size: tuple[float, ...]
    pos: tuple[float, ...]
    quat: tuple[float, ...] = (1.0, 0.0, 0.0, 0.0)


class Surface3(Surface):
    """A surface in 3-D space with phi its signed distance (m), so its gradient is the normal."""

    dim = 3

    def phi(self, x: np.ndarray) -> float:
        return self.distance(x)

    def gradient(self, x: np.ndarray) -> np.ndarray:
        return self.normal(x)

    @abstractmethod
    def path(self, start: np.ndarray, end: np.ndarray, tol: float = 1e-6) -> Curve:
        """The shortest path on the surface from start to end (both on it within tol m)."""

    @abstractmethod
    def geom(self, tip_radius: float) -> Geom:
        """The MuJoCo geom whose contact with a tip sphere of tip_radius (m) keeps the tip point on phi = 0."""


@dataclass(frozen=True)
class Plane(Surface3):
    """phi(x) = n . (x - p): the plane through point p with unit outward normal n."""

    point: tuple[float, float, float]
    normal_vector: tuple[float, float, float]

    def __post_init__(self) -> None:
        object.__setattr__(self, "_p", np.asarray(self.point, dtype=float))
        object.__setattr__(self, "_n", _unit(self.normal_vector, "the plane's normal"))

    def distance(self, x: np.ndarray) -> float:
        return float(self._n @ (np.asarray(x[:3], dtype=float) - self._p))

    def distances(self, x: np.ndarray) -> np.ndarray:
        return (np.asarray(x, dtype=float)[:, :3] - self._p) @ self._n

    def normal(self, x: np.ndarray) -> np.ndarray:
        return self._n.copy()

    def closest_point(self, x: np.ndarray) -> np.ndarray:
        return np.asarray(x[:3], dtype=float) - self.distance(x) * self._n

    def kernel_params(self) -> np.ndarray:
        return np.array([PLANE, *self._p, *self._n])

    def path(self, start: np.ndarray, end: np.ndarray, tol: float = 1e-6) -> Curve:
        return straight_path(self, start, end, tol)

    def curvature_term(self, x: np.ndarray, v: np.ndarray) -> float:
        return 0.0

    def wireframe(self) -> list[np.ndarray]:
        u, v = _basis(self._n)
        g = np.linspace(-0.15, 0.15, 7)
        ends = np.array([-0.15, 0.15])
        strips = [self._p + a * u + ends[:, None] * v for a in g]
        return strips + [self._p + a * v + ends[:, None] * u for a in g]

    def geom(self, tip_radius: float) -> Geom:
        pos = self._p - tip_radius * self._n
        return Geom("plane", (0.4, 0.4, 0.01), tuple(pos), tuple(quat_z_to(self._n)))


@dataclass(frozen=True)
class Sphere(Surface3):
    """phi(x) = |x - c| - r, the tip outside the sphere of centre c and radius r."""

    centre: tuple[float, float, float]
    radius: float

    def __post_init__(self) -> None:
        if not self.radius > 0 or not math.isfinite(self.radius):
            raise ValueError(f"radius must be a positive number of metres, got {self.radius}")
        object.__setattr__(self, "_c", np.asarray(self.centre, dtype=float))

    def distance(self, x: np.ndarray) -> float:
        return float(np.linalg.norm(np.asarray(x[:3], dtype=float) - self._c) - self.radius)

    def distances(self, x: np.ndarray) -> np.ndarray:
        return np.linalg.norm(np.asarray(x, dtype=float)[:, :3] - self._c, axis=1) - self.radius

    def normal(self, x: np.ndarray) -> np.ndarray:
        d = np.asarray(x[:3], dtype=float) - self._c
        return d / math.sqrt(d @ d)

    def closest_point(self, x: np.ndarray) -> np.ndarray:
        d = np.asarray(x[:3], dtype=float) - self._c
        nd = float(np.linalg.norm(d))
        if nd == 0.0:
            raise ValueError("the centre of a sphere has no unique closest point")
        return self._c + self.radius * d / nd

    def kernel_params(self) -> np.ndarray:
        return np.array([SPHERE, *self._c, self.radius])

    def path(self, start: np.ndarray, end: np.ndarray, tol: float = 1e-6) -> Curve:
        for name, p in (("start", start), ("end", end)):
            self.check_on(name, p, tol)
        a, b = self.normal(start), self.normal(end)
        if float(a @ b) < -1.0 + 1e-9:
            raise ValueError("start and end are opposite points of the sphere: no unique great-circle arc")
        return GreatCircle(self._c, self.radius, a, b)

    def curvature_term(self, x: np.ndarray, v: np.ndarray) -> float:
        return float(v @ v) / self.radius

    def wireframe(self) -> list[np.ndarray]:
        th = np.linspace(0, 2 * np.pi, 121)
        r = self.radius
        lat = []
        for b in np.linspace(-np.pi / 2, np.pi / 2, 9)[1:-1]:
            ring = np.column_stack([np.cos(th), np.sin(th), np.zeros_like(th)]) * r * np.cos(b)
            lat.append(self._c + ring + np.array([0.0, 0.0, r * np.sin(b)]))
        ph = np.linspace(-np.pi / 2, np.pi / 2, 61)
        lon = [self._c + np.column_stack([r * np.cos(ph) * np.cos(a), r * np.cos(ph) * np.sin(a), r * np.sin(ph)])
               for a in np.linspace(0, 2 * np.pi, 13)[:-1]]  # fmt: skip
        return lat + lon

    def geom(self, tip_radius: float) -> Geom:
        return Geom("sphere", (self.radius - tip_radius,), tuple(self._c))


@dataclass(frozen=True)
class Cylinder(Surface3):
    """phi(x) = distance of x from the axis (through p along unit a) minus r; the tip outside.

    Attributes:
        half_length: the MuJoCo geom's half length along the axis, m (the surface itself is infinite).
    """

    point: tuple[float, float, float]
    axis: tuple[float, float, float]
    radius: float
    half_length: float = 0.3

    def __post_init__(self) -> None:
        if not self.radius > 0 or not math.isfinite(self.radius):
            raise ValueError(f"radius must be a positive number of metres, got {self.radius}")
        object.__setattr__(self, "_p", np.asarray(self.point, dtype=float))
        object.__setattr__(self, "_a", _unit(self.axis, "the cylinder's axis"))

    def _radial(self, x: np.ndarray) -> tuple[np.ndarray, float]:
        d = np.asarray(x[:3], dtype=float) - self._p
        along = float(d @ self._a)
        return d - along * self._a, along

    def distance(self, x: np.ndarray) -> float:
        return float(np.linalg.norm(self._radial(x)[0]) - self.radius)

    def normal(self, x: np.ndarray) -> np.ndarray:
        r = self._radial(x)[0]
        return r / math.sqrt(r @ r)

    def closest_point(self, x: np.ndarray) -> np.ndarray:
        r, along = self._radial(x)
        nr = float(np.linalg.norm(r))
        if nr == 0.0:
            raise ValueError("a point on the cylinder's axis has no unique closest point")
        return self._p + along * self._a + self.radius * r / nr

    def kernel_params(self) -> np.ndarray:
        return np.array([CYLINDER, *self._p, *self._a, self.radius])

    def path(self, start: np.ndarray, end: np.ndarray, tol: float = 1e-6) -> Curve:
        for name, p in (("start", start), ("end", end)):
            self.check_on(name, p, tol)
        (ra, za), (rb, zb) = self._radial(start), self._radial(end)
        u = ra / np.linalg.norm(ra)
        v = np.cross(self._a, u)
        sweep = math.atan2(float(rb @ v), float(rb @ u))  # the shorter way round
        return Helix(self._p, self._a, u, v, self.radius, za, zb, sweep)

    def curvature_term(self, x: np.ndarray, v: np.ndarray) -> float:
        across = v - (v @ self._a) * self._a  # only the motion round the axis bends
        return float(across @ across) / self.radius

    def wireframe(self) -> list[np.ndarray]:
        u, v = _basis(self._a)
        th = np.linspace(0, 2 * np.pi, 121)
        ring = self.radius * (np.cos(th)[:, None] * u + np.sin(th)[:, None] * v)
        h = self.half_length
        rings = [self._p + z * self._a + ring for z in np.linspace(-h, h, 7)]
        ends = np.array([-h, h])[:, None] * self._a
        lines = [
            self._p + ends + self.radius * (np.cos(a) * u + np.sin(a) * v) for a in np.linspace(0, 2 * np.pi, 13)[:-1]
        ]
        return rings + lines

    def geom(self, tip_radius: float) -> Geom:
        return Geom("cylinder", (self.radius - tip_radius, self.half_length), tuple(self._p), tuple(quat_z_to(self._a)))


# -- paths on them: p(u), u in [0, 1], at constant speed, so s = u * length -------------------------


class Curve(ABC):
    """A path of constant speed in its parameter u in [0, 1]: arc length s = u * length (m)."""

    length: float

    @abstractmethod
    def _at(self, u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """p(u), p'(u), p''(u), each (..., 3)."""

    def point(self, s: np.ndarray | float) -> np.ndarray:
        """Position at arc length s (one value or an array), m: shape (..., 3)."""
        return self._at(np.asarray(s, dtype=float) / self.length if self.length > 0 else np.zeros_like(s))[0]

    def kinematics(self, s: np.ndarray, sd: np.ndarray, sdd: np.ndarray) -> tuple[np.ndarray, ...]:
        """Position, velocity and acceleration (..., 3) of points moving with s(t), sdot, sddot."""
        L = self.length if self.length > 0 else 1.0
        p, dp, ddp = self._at(np.asarray(s, dtype=float) / L)
        ud, udd = (np.asarray(sd) / L)[..., None], (np.asarray(sdd) / L)[..., None]
        return p, dp * ud, ddp * ud * ud + dp * udd


def straight_path(surface: Surface, start: np.ndarray, end: np.ndarray, tol: float = 1e-6) -> Line:
    """The straight path on a flat surface from start to end, both on it within tol metres."""
    for name, p in (("start", start), ("end", end)):
        surface.check_on(name, p, tol)
    return Line(np.asarray(start, dtype=float), np.asarray(end, dtype=float))


class Line(Curve):
    def __init__(self, a: np.ndarray, b: np.ndarray) -> None:
        self.a, self.b = a, b
        self.length = float(np.linalg.norm(b - a))

    def _at(self, u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        u = np.asarray(u)[..., None]
        d = self.b - self.a
        shape = (*u.shape[:-1], len(d))  # 3-D, or the planar arm's 2-D (a wave's nominal line)
        return self.a + u * d, np.broadcast_to(d, shape), np.zeros(shape)


class GreatCircle(Curve):
    """The great-circle arc from unit direction a to b about the centre c (radius r)."""

    def __init__(self, c: np.ndarray, r: float, a: np.ndarray, b: np.ndarray) -> None:
        self.c, self.r = c, r
        self.theta = math.acos(max(-1.0, min(1.0, float(a @ b))))
        w = b - (a @ b) * a
        nw = float(np.linalg.norm(w))
        self.e1, self.e2 = a, (w / nw if nw > 0 else np.zeros(3))
        self.length = r * self.theta

    def _at(self, u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        th = (np.asarray(u) * self.theta)[..., None]
        radial = np.cos(th) * self.e1 + np.sin(th) * self.e2
        tangent = -np.sin(th) * self.e1 + np.cos(th) * self.e2
        return self.c + self.r * radial, self.r * self.theta * tangent, -self.r * self.theta**2 * radial


class Helix(Curve):
    """Round the axis (point p, unit a) from angle 0 (direction u) by sweep rad, from height z0 to z1."""

    def __init__(self, p: np.ndarray, a: np.ndarray, u: np.ndarray, v: np.ndarray, r: float,
                 z0: float, z1: float, sweep: float) -> None:  # fmt: skip
        self.p, self.a, self.u, self.v, self.r = p, a, u, v, r
        self.z0, self.dz, self.sweep = z0, z1 - z0, sweep
        self.length = math.hypot(r * sweep, z1 - z0)

    def _at(self, u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        u = np.asarray(u)[..., None]
        th = u * self.sweep
        radial = np.cos(th) * self.u + np.sin(th) * self.v
        tangent = -np.sin(th) * self.u + np.cos(th) * self.v
        pos = self.p + (self.z0 + u * self.dz) * self.a + self.r * radial
        return pos, self.r * self.sweep * tangent + self.dz * self.a, -self.r * self.sweep**2 * radial
