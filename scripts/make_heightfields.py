"""Write the height fields the UR5's freeform built-ins slide on (mjforce/scenario/built_in/*.npy).

Each is a grid of heights (m above the base, rows along y, columns along x) over the extent
[0.30, 0.60] x [-0.05, 0.25] m at 3 mm, made of smooth Gaussian bumps and hollows (so its
curvature stays far below the 5 mm tip's: the smallest concave radius is printed). Run from
the repository's root; the files are committed, so this is only for changing them.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from mjforce.world.freeform import HeightField

EXTENT = (0.30, 0.60, -0.05, 0.25)
STEP_M = 0.003
#: (x m, y m, height m, width sigma m) of each bump; a hollow has a negative height
FIELDS = {
    "bumps-a.npy": [(0.40, 0.10, 0.004, 0.020), (0.47, 0.11, -0.003, 0.018), (0.52, 0.09, 0.005, 0.025),
                    (0.44, 0.05, 0.003, 0.030)],
    "bumps-b.npy": [(0.39, 0.09, -0.004, 0.022), (0.45, 0.10, 0.005, 0.020), (0.50, 0.12, 0.003, 0.015),
                    (0.55, 0.08, -0.002, 0.030)],
}  # fmt: skip


def heights(bumps: list[tuple[float, float, float, float]]) -> np.ndarray:
    x0, x1, y0, y1 = EXTENT
    xs = np.arange(x0, x1 + 1e-9, STEP_M)
    ys = np.arange(y0, y1 + 1e-9, STEP_M)
    X, Y = np.meshgrid(xs, ys)  # rows along y, columns along x
    h = np.zeros_like(X)
    for bx, by, a, s in bumps:
        h += a * np.exp(-((X - bx) ** 2 + (Y - by) ** 2) / (2 * s * s))
    return h


def main() -> None:
    out = Path(__file__).resolve().parent.parent / "mjforce" / "scenario" / "built_in"
    for name, bumps in FIELDS.items():
        h = heights(bumps)
        np.save(out / name, h)
        r = HeightField(h, EXTENT, 0.2).min_concave_radius()
        print(f"{name}: {h.shape[0]} x {h.shape[1]} heights, {h.min() * 1e3:+.2f} to {h.max() * 1e3:+.2f} mm, "
              f"smallest concave radius {r * 1e3:.0f} mm")  # fmt: skip


if __name__ == "__main__":
    main()
