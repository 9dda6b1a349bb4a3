"""Surface error: the surface the plan, the IK and the known-surface normal assume, made to
differ from MuJoCo's (scenario keys ``surface_error.*``).

MuJoCo's surface (the truth: contact, metrics, the recorded normal) stays as it is. The
assumed surface is the true one moved about the task's start point x0 (on the true surface,
outward normal n0 there, t the direction from the start to the end point):

1. ``tilt_deg``: turned by that angle about the axis n0 x t through x0. Positive tilts the
   assumed surface into the true one along the path: its tangent at x0 turns from t towards
   -n0, so the plan's far end lies inside the true surface.
2. ``radius_scale`` (circles, spheres, cylinders): its radius times the factor, keeping x0 and
   the normal there: a curvature error.
3. ``offset_m``: moved along its normal at x0 by this distance (> 0: outside the true surface).

The plan runs on the assumed surface between the points nearest the task's start and end
points; the tip still starts in contact with the true surface (``start_posture``). Since the
tip cannot follow a path off the real surface, the metrics' tangential position error (the
error's part along the true surface) is the one to read beside the full one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mjforce.world.dynamics import Dynamics
from mjforce.world.surface import Circle, Cylinder, Plane, Sphere, Surface


@dataclass(frozen=True)
class SurfaceError:
    """How the assumed surface differs from the true one (module docstring).

    Attributes:
        offset_m: shift along the normal at the start point, m (> 0: outside the true surface).
        radius_scale: the radius's factor (curved surfaces), dimensionless.
        tilt_deg: turn about the start point, degrees (> 0: into the true surface along the path).
    """

    offset_m: float = 0.0
    radius_scale: float = 1.0
    tilt_deg: float = 0.0

    @property
    def exact(self) -> bool:
        return self.offset_m == 0.0 and self.radius_scale == 1.0 and self.tilt_deg == 0.0

    def describe(self) -> dict[str, float]:
        """The keys that make the assumed surface differ, with their values (empty: exact)."""
        base = SurfaceError()
        return {
            k: getattr(self, k)
            for k in ("offset_m", "radius_scale", "tilt_deg")
            if getattr(self, k) != getattr(base, k)
        }


def _rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rodrigues: the 3 x 3 rotation by angle (rad) about a unit axis."""
    K = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    return np.eye(3) + math.sin(angle) * K + (1.0 - math.cos(angle)) * (K @ K)


def _as3(v: np.ndarray) -> np.ndarray:
    out = np.zeros(3)
    out[: len(v)] = v
    return out


def assumed(surface: Surface, start: np.ndarray, end: np.ndarray, err: SurfaceError) -> Surface:
    """The surface the plan assumes (module docstring); ValueError naming the key if the error
    does not apply to this surface."""
    x0 = _as3(surface.closest_point(np.asarray(start, dtype=float)))
    n0 = _as3(surface.normal(x0[: surface.dim]))
    t = _as3(np.asarray(end, dtype=float)) - x0
    t -= (t @ n0) * n0
    if np.linalg.norm(t) == 0.0:
        raise ValueError("tilt_deg: the start and end points give no direction along the surface")
    axis = np.cross(n0, t / np.linalg.norm(t))
    R = _rotation(axis / np.linalg.norm(axis), math.radians(err.tilt_deg))
    n1 = R @ n0  # the assumed normal at x0
    shift = err.offset_m * n1
    s = err.radius_scale
    if s <= 0:
        raise ValueError("radius_scale: must be > 0")

    def moved(c: np.ndarray) -> np.ndarray:  # a centre (of curvature at x0): turned, scaled, shifted
        return x0 + s * (R @ (c - x0)) + shift

    if isinstance(surface, Circle):
        c = moved(_as3(np.asarray(surface.centre, dtype=float)))
        return Circle((float(c[0]), float(c[1])), surface.radius * s)
    if isinstance(surface, Sphere):
        c = moved(np.asarray(surface.centre, dtype=float))
        return Sphere(tuple(map(float, c)), surface.radius * s)
    if isinstance(surface, Cylinder):
        a = np.asarray(surface.axis, dtype=float) / np.linalg.norm(surface.axis)
        p = np.asarray(surface.point, dtype=float)
        foot = p + a * float((x0 - p) @ a)  # the axis point nearest x0: the centre of curvature
        return Cylinder(
            tuple(map(float, moved(foot))), tuple(map(float, R @ a)), surface.radius * s, surface.half_length
        )
    if isinstance(surface, Plane):
        if s != 1.0:
            raise ValueError("radius_scale: only for curved surfaces (a circle, sphere or cylinder), not a plane")
        return Plane(tuple(map(float, x0 + shift)), tuple(map(float, n1)))
    raise ValueError(f"offset_m: no surface error for a {type(surface).__name__}")


def start_posture(dyn: Dynamics, q: np.ndarray, x: np.ndarray, iterations: int = 20) -> np.ndarray:
    """The posture near q (the plan's start) whose tip is at x (on the true surface): Gauss-Newton
    on the tip's position, and for a 3-D task on its orientation too (kept as at q)."""
    q = np.asarray(q, dtype=float).copy()
    d = len(x)
    _, R0 = dyn.tip_pose(q)
    for _ in range(iterations):
        p, R = dyn.tip_pose(q)
        dx = np.asarray(x, dtype=float) - p[:d]
        if d == 2:  # the planar arm: its plane's position only
            J, err = dyn.tip_jacobian(q)[:2], dx
        else:  # orientation error as a small rotation vector, vee(R0 R^T - R R0^T) / 2
            E = R0 @ R.T
            dw = 0.5 * np.array([E[2, 1] - E[1, 2], E[0, 2] - E[2, 0], E[1, 0] - E[0, 1]])
            J, err = dyn.tip_jacobian6(q), np.concatenate([dx, dw])
        step = np.linalg.lstsq(J, err, rcond=None)[0]
        q += step
        if np.linalg.norm(step) < 1e-14:
            break
    return q
