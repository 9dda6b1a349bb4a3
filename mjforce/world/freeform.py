"""Freeform surfaces: a wave and a height field, and how MuJoCo is made to touch them.

``Wave`` (the planar arm's profile y = h(x) in its plane, or z = h(x) in 3-D) and
``HeightField`` (z = h(x, y) from a grid of heights) are heights over a base
(``mjforce.world.height``, which holds their compiled geometry). Each has a nominal
surface, the flat one the plan runs on (``nominal``): the wave's mean line or plane, the
height field's base plane. No plan, IK or plugin reads the freeform itself.

MuJoCo's own freeform geoms do not give a usable contact for a sliding tip: its height
field is a set of triangulated prisms, so the contact normal jumps from facet to facet
(or, on a fine grid, MuJoCo returns tens of contacts at once and the normal is biased),
and its meshes collide as their convex hulls, which fill every hollow of a wave
(docs/surfaces.md, "Freeform surfaces": measured). So the truth here is a **proxy**: a box on a
mocap body whose top face is the tangent plane of the surface at the point nearest the
tip's centre, one tip radius inside, moved before every physics step (``place_proxy``).
MuJoCo then solves the contact as for any rigid plane: its distance is the tip's true
distance from the surface to second order in the one physics step the tip position lags,
its normal the surface's own normal, one contact, and friction against a surface at rest
(a mocap body has no velocity). Its limit: one contact point, so the surface's concave
radius of curvature must exceed the tip's radius (else the sphere would touch it at two
points); ``check_tip`` refuses a surface that does not.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from mjforce.world import height as H
from mjforce.world.surface import Curve, Plane, Surface, straight_path

#: the proxy box: half sizes along its face (m) and its half thickness (m)
PROXY_HALF_SIZE_M = 0.02
PROXY_HALF_THICKNESS_M = 0.005
#: the mocap body that carries the proxy
PROXY_BODY = "surface_proxy"


class HeightSurface(Surface):
    """A height over a base (``mjforce.world.height``): phi its signed distance (m), so its
    gradient is the unit normal."""

    _params: np.ndarray

    def kernel_params(self) -> np.ndarray:
        return self._params.copy()

    def _closest(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
        point, normal = np.zeros(self.dim), np.zeros(self.dim)
        dist = H.closest(self._params, np.ascontiguousarray(np.asarray(x, dtype=float)[: self.dim]), point, normal)
        return point, normal, float(dist)

    def phi(self, x: np.ndarray) -> float:
        return self.distance(x)

    def gradient(self, x: np.ndarray) -> np.ndarray:
        return self.normal(x)

    def normal(self, x: np.ndarray) -> np.ndarray:
        return self._closest(x)[1]

    def closest_point(self, x: np.ndarray) -> np.ndarray:
        return self._closest(x)[0]

    def distance(self, x: np.ndarray) -> float:
        return self._closest(x)[2]

    def height(self, u: np.ndarray) -> np.ndarray:
        """The height h at each row of u (points x (d - 1)), m."""
        u = np.atleast_2d(np.asarray(u, dtype=float))
        return np.array([H.height(self._params, r[0], r[1] if len(r) > 1 else 0.0)[0] for r in u])

    def nominal(self) -> Surface:
        """The flat surface the plan runs on."""
        raise NotImplementedError

    def path(self, start: np.ndarray, end: np.ndarray, tol: float = 1e-6) -> Curve:
        raise ValueError("the plan runs on the surface's nominal, not on the freeform itself")

    def min_concave_radius(self) -> float:
        """The smallest radius of curvature of the surface's hollows, m (inf: none)."""
        raise NotImplementedError

    def check_tip(self, tip_radius: float) -> None:
        """ValueError unless a tip sphere of this radius (m) touches the surface at one point."""
        r = self.min_concave_radius()
        if r <= tip_radius:
            raise ValueError(f"its hollows curve with a radius down to {r * 1e3:.3g} mm, at most the tip's radius "
                             f"{tip_radius * 1e3:g} mm: the tip sphere would touch it at two points")  # fmt: skip


@dataclass(frozen=True)
class Wave(HeightSurface):
    """h = level + A sin(2 pi x / wavelength + phase) along x: y = h in the planar arm's plane
    (dim 2), z = h in 3-D (dim 3).

    Attributes:
        level_m: the mean height, m.
        amplitude_m: A, m.
        wavelength_m: m.
        phase_rad: rad.
        dim: 2 (the planar arm) or 3.
    """

    level_m: float
    amplitude_m: float
    wavelength_m: float
    phase_rad: float = 0.0
    dim: int = 2

    def __post_init__(self) -> None:
        if not self.wavelength_m > 0 or not math.isfinite(self.wavelength_m):
            raise ValueError(f"wavelength_m: must be a positive number of metres, got {self.wavelength_m}")
        if not math.isfinite(self.amplitude_m) or self.amplitude_m < 0:
            raise ValueError(f"amplitude_m: must be >= 0 m, got {self.amplitude_m}")
        k = 2 * math.pi / self.wavelength_m
        params = [H.WAVE, self.dim, self.level_m, self.amplitude_m, k, self.phase_rad]
        object.__setattr__(self, "_params", np.array(params, dtype=float))

    def min_concave_radius(self) -> float:
        k = 2 * math.pi / self.wavelength_m
        return math.inf if self.amplitude_m == 0 else 1.0 / (self.amplitude_m * k * k)

    def nominal(self) -> Surface:
        return Flat(self.level_m, self.dim)

    def curvature_rms_per_m(self) -> float:
        """The RMS of the profile's curvature A k^2 sin(.) along x (small slopes), 1/m."""
        k = 2 * math.pi / self.wavelength_m
        return self.amplitude_m * k * k / math.sqrt(2.0)

    def wireframe(self) -> list[np.ndarray]:
        x = np.linspace(-0.1, 0.9, 2001)
        h = self.height(x[:, None])
        if self.dim == 2:
            return [np.column_stack([x, h, np.zeros_like(x)])]
        return [np.column_stack([x, np.full_like(x, y), h]) for y in np.linspace(-0.3, 0.3, 7)]


def Flat(level_m: float, dim: int) -> Surface:
    """The flat nominal at a height: the line y = level in the planar arm's plane (a wave of no
    amplitude, whose paths are straight), the plane z = level in 3-D."""
    if dim == 3:
        return Plane((0.0, 0.0, level_m), (0.0, 0.0, 1.0))
    return FlatLine(level_m, 0.0, 1.0)


class FlatLine(Wave):
    """The line y = level in the planar arm's plane: the nominal of a wave; its paths are straight."""

    def path(self, start: np.ndarray, end: np.ndarray, tol: float = 1e-6) -> Curve:
        return straight_path(self, start, end, tol)

    def curvature_term(self, x: np.ndarray, v: np.ndarray) -> float:
        return 0.0


@dataclass(frozen=True, eq=False)
class HeightField(HeightSurface):
    """z = base + heights interpolated over the extent (``mjforce.world.height``), 3-D.

    Attributes:
        heights_m: the grid, rows along y and columns along x, m above the base.
        extent_m: (x_min, x_max, y_min, y_max), m.
        base_m: the height of zero, m.
    """

    heights_m: np.ndarray
    extent_m: tuple[float, float, float, float]
    base_m: float = 0.0
    dim: int = 3

    def __post_init__(self) -> None:
        h = np.asarray(self.heights_m)
        if h.ndim != 2 or h.shape[0] < 4 or h.shape[1] < 4:
            raise ValueError(f"file: a 2-D array of at least 4 x 4 heights is needed, got shape {h.shape}")
        if not np.issubdtype(h.dtype, np.number) or not np.all(np.isfinite(h)):
            raise ValueError("file: every height must be a finite number of metres")
        x0, x1, y0, y1 = (float(v) for v in self.extent_m)
        if not (x0 < x1 and y0 < y1) or not all(map(math.isfinite, (x0, x1, y0, y1))):
            raise ValueError(f"extent_m: [x_min, x_max, y_min, y_max] with min < max, got {list(self.extent_m)}")
        rows, cols = h.shape
        params = [H.HEIGHTFIELD, 3, x0, x1, y0, y1, self.base_m, cols, rows, *h.astype(float).ravel()]
        object.__setattr__(self, "_params", np.array(params, dtype=float))

    def nominal(self) -> Surface:
        return Flat(self.base_m, 3)

    def min_concave_radius(self) -> float:
        """From the interpolated surface on a grid 4x finer than the nodes (second differences)."""
        x0, x1, y0, y1 = self.extent_m
        rows, cols = np.shape(self.heights_m)
        xs, ys = np.linspace(x0, x1, 4 * cols), np.linspace(y0, y1, 4 * rows)
        z = np.array([[H.height(self._params, x, y)[0] for x in xs] for y in ys])
        hx, hy = xs[1] - xs[0], ys[1] - ys[0]
        kx = (z[:, 2:] - 2 * z[:, 1:-1] + z[:, :-2]) / hx**2  # > 0: a hollow
        ky = (z[2:, :] - 2 * z[1:-1, :] + z[:-2, :]) / hy**2
        top = max(float(kx.max()), float(ky.max()), 0.0)
        return math.inf if top == 0.0 else 1.0 / top

    def wireframe(self) -> list[np.ndarray]:
        x0, x1, y0, y1 = self.extent_m
        xs, ys = np.linspace(x0, x1, 81), np.linspace(y0, y1, 81)
        strips = []
        for y in np.linspace(y0, y1, 11):
            strips.append(np.column_stack([xs, np.full_like(xs, y), self.height(np.column_stack([xs, 0 * xs + y]))]))
        for x in np.linspace(x0, x1, 11):
            strips.append(np.column_stack([np.full_like(ys, x), ys, self.height(np.column_stack([0 * ys + x, ys]))]))
        return strips


def add_proxy(spec: mujoco.MjSpec, name: str = "surface") -> None:
    """A mocap body carrying the proxy box named ``name`` (the surface geom) into the spec's
    worldbody; the loop places it before every physics step (``place_proxy``)."""
    body = spec.worldbody.add_body(name=PROXY_BODY, mocap=True)
    half = PROXY_HALF_SIZE_M
    body.add_geom(name=name, type=mujoco.mjtGeom.mjGEOM_BOX, size=[half, half, PROXY_HALF_THICKNESS_M],
                  contype=0, conaffinity=0, density=0.0, rgba=[0.8, 0.5, 0.3, 0.6])  # fmt: skip


def proxy_params(mj: mujoco.MjModel, tip_radius: float) -> np.ndarray:
    """[mocap id + 1 (0: no proxy), tip radius m, half thickness m]: what the loop places it by."""
    body = mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_BODY, PROXY_BODY)
    if body < 0:
        return np.zeros(3)
    return np.array([float(mj.body_mocapid[body] + 1), tip_radius, PROXY_HALF_THICKNESS_M])


def place(mj: mujoco.MjModel, data: mujoco.MjData, surface: HeightSurface, tip_site: int, tip_radius: float) -> None:
    """Put the proxy under the tip as it is now (the loop's start; the loop does it itself after)."""
    mujoco.mj_kinematics(mj, data)
    body = mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_BODY, PROXY_BODY)
    m = int(mj.body_mocapid[body])
    H.place_proxy(surface.kernel_params(), tip_radius, PROXY_HALF_THICKNESS_M, data.site_xpos[tip_site].copy(),
                  data.mocap_pos[m], data.mocap_quat[m])  # fmt: skip
    mujoco.mj_kinematics(mj, data)
