"""Freeform surfaces as a height over a base: their geometry, compiled (``mjforce.world.freeform``).

A surface of this kind is h(u) along an "up" axis over the other coordinates u: for the
planar arm y = h(x) in its plane (d = 2), in 3-D z = h(x, y) (d = 3). phi = 0 is the
locus of the tip's centre, as for every mjforce surface. Two height functions:

- WAVE: h = level + A sin(k u_0 + phase), k = 2 pi / wavelength (along x in either case);
- HEIGHTFIELD: a grid of heights (rows along y, columns along x) over an extent, read
  between its nodes by bicubic Catmull-Rom interpolation, so the height and its gradient
  (the normal) are continuous everywhere: no facet jumps. Outside the extent the edge
  height holds.

The closest point of the surface to a point p is found by the projection iteration
u <- (p - d n(u))_u with d = n(u) . (p - s(u)): exact in one step on a plane, and
converging at the rate |d| kappa elsewhere (kappa the curvature): at once near the surface, in
a few tens of steps a centimetre off a wave of 3 cm radius of curvature; at most
``CLOSEST_ITERATIONS`` are run, until a step moves u by less than 1e-14 m.

Parameters (``params``, as ``Surface.kernel_params`` gives them):
WAVE [kind, d, level, A, k, phase]; HEIGHTFIELD [kind, 3, x_min, x_max, y_min, y_max,
base, columns, rows, heights (rows x columns, row-major)].
"""

from __future__ import annotations

import math

import numpy as np

from mjforce.compiled.kernel import jit

#: the kinds of freeform surface (they follow mjforce.world.surface's CIRCLE..CYLINDER)
WAVE, HEIGHTFIELD = 4, 5
#: iterations of the closest-point projection (each a height and gradient evaluation)
CLOSEST_ITERATIONS = 60


@jit
def _catmull_rom(p0: float, p1: float, p2: float, p3: float, t: float) -> tuple[float, float]:
    """The Catmull-Rom cubic through p1 (t = 0) and p2 (t = 1), and its derivative in t."""
    a = -0.5 * p0 + 1.5 * p1 - 1.5 * p2 + 0.5 * p3
    b = p0 - 2.5 * p1 + 2.0 * p2 - 0.5 * p3
    c = -0.5 * p0 + 0.5 * p2
    return ((a * t + b) * t + c) * t + p1, (3.0 * a * t + 2.0 * b) * t + c


@jit
def _node(params: np.ndarray, row: int, col: int) -> float:
    cols, rows = int(params[7]), int(params[8])
    row, col = min(max(row, 0), rows - 1), min(max(col, 0), cols - 1)
    return params[9 + row * cols + col]


@jit
def height(params: np.ndarray, u0: float, u1: float) -> tuple[float, float, float]:
    """(h, dh/du0, dh/du1) at u = (u0, u1) (u1 unused for a planar surface), m and m/m."""
    if params[0] == WAVE:
        level, amp, k, phase = params[2], params[3], params[4], params[5]
        arg = k * u0 + phase
        return level + amp * math.sin(arg), amp * k * math.cos(arg), 0.0
    x0, x1, y0, y1, base = params[2], params[3], params[4], params[5], params[6]
    cols, rows = int(params[7]), int(params[8])
    hx, hy = (x1 - x0) / (cols - 1), (y1 - y0) / (rows - 1)
    inside_x, inside_y = x0 <= u0 <= x1, y0 <= u1 <= y1  # outside: the edge's height holds (no slope)
    gx = (min(max(u0, x0), x1) - x0) / hx
    gy = (min(max(u1, y0), y1) - y0) / hy
    i, j = min(int(gx), cols - 2), min(int(gy), rows - 2)
    tx, ty = gx - i, gy - j
    vals = np.empty(4)
    ders = np.empty(4)
    for r in range(4):  # along x in each of the four rows, then across them along y
        row = j - 1 + r
        vals[r], ders[r] = _catmull_rom(_node(params, row, i - 1), _node(params, row, i), _node(params, row, i + 1),
                                        _node(params, row, i + 2), tx)  # fmt: skip
    h, dh_dty = _catmull_rom(vals[0], vals[1], vals[2], vals[3], ty)
    dh_dtx = _catmull_rom(ders[0], ders[1], ders[2], ders[3], ty)[0]
    return base + h, (dh_dtx / hx if inside_x else 0.0), (dh_dty / hy if inside_y else 0.0)


@jit
def closest(params: np.ndarray, p: np.ndarray, point: np.ndarray, normal: np.ndarray) -> float:
    """The surface's point nearest p into ``point``, its unit outward normal into ``normal``
    (both of the task's dimension d = params[1]); returns the signed distance of p, m."""
    d = int(params[1])
    up = d - 1  # the height's axis: y in the plane, z in 3-D
    u0 = p[0]
    u1 = p[1] if d == 3 else 0.0
    dist = 0.0
    for _ in range(CLOSEST_ITERATIONS):
        h, g0, g1 = height(params, u0, u1)
        norm = math.sqrt(1.0 + g0 * g0 + g1 * g1)
        n0, n1, nu = -g0 / norm, -g1 / norm, 1.0 / norm
        dist = (p[0] - u0) * n0 + (p[up] - h) * nu + ((p[1] - u1) * n1 if d == 3 else 0.0)
        v0, v1 = p[0] - dist * n0, (p[1] - dist * n1 if d == 3 else 0.0)
        moved = abs(v0 - u0) + abs(v1 - u1)
        u0, u1 = v0, v1
        if moved < 1e-14:  # converged (near the surface, at once)
            break
    h, g0, g1 = height(params, u0, u1)
    norm = math.sqrt(1.0 + g0 * g0 + g1 * g1)
    point[0], normal[0] = u0, -g0 / norm
    if d == 3:
        point[1], normal[1] = u1, -g1 / norm
    point[up], normal[up] = h, 1.0 / norm
    dist = 0.0
    for a in range(d):
        dist += (p[a] - point[a]) * normal[a]
    return dist


@jit
def place_proxy(params: np.ndarray, tip_radius: float, half_thickness: float, tip: np.ndarray,
                pos: np.ndarray, quat: np.ndarray) -> None:  # fmt: skip
    """The MuJoCo box that stands in for the surface under the tip (``mjforce.world.freeform``):
    its top face tangent to the surface at the point nearest the tip's centre ``tip`` (world,
    3), one tip radius inside, so the tip sphere touches it where its centre is on phi = 0:
    the box's centre into ``pos`` and its rotation (+z onto the normal, MuJoCo's w x y z) into
    ``quat``."""
    d = int(params[1])
    point, normal = np.zeros(d), np.zeros(d)
    closest(params, tip[:d], point, normal)
    n = np.zeros(3)
    n[:d] = normal
    back = tip_radius + half_thickness
    for a in range(3):
        pos[a] = (point[a] if a < d else tip[a]) - back * n[a]
    # the shortest rotation of +z onto n: q = (1 + n_z, -n_y, n_x, 0) normalised (n_z > -1: the
    # height's normal points up)
    w, x, y = 1.0 + n[2], -n[1], n[0]
    norm = math.sqrt(w * w + x * x + y * y)
    quat[0], quat[1], quat[2], quat[3] = w / norm, x / norm, y / norm, 0.0
