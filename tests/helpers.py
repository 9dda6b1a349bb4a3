"""Small helpers the tests share."""

from __future__ import annotations

import numpy as np


def two_link_ik(p: np.ndarray, l1: float = 0.38, l2: float = 0.38) -> np.ndarray:
    """Elbow-up inverse kinematics of the planar two-link arm (independent of mjforce.task)."""
    x, y = p
    q2 = -np.arccos((x * x + y * y - l1 * l1 - l2 * l2) / (2 * l1 * l2))
    q1 = np.arctan2(y, x) - np.arctan2(l2 * np.sin(q2), l1 + l2 * np.cos(q2))
    return np.array([q1, q2])


def surface_point(centre: tuple[float, float], radius: float, angle_deg: float) -> np.ndarray:
    a = np.radians(angle_deg)
    return np.asarray(centre) + radius * np.array([np.cos(a), np.sin(a)])
