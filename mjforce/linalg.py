"""Small dense solves for the per-step hot paths.

numpy.linalg.solve costs ~6 microseconds for a 2 x 2 system, almost all of it
dispatch; the planar arm solves several per control step. Cramer's rule does
the 2 x 2 case in well under one; other sizes go to numpy.
"""

from __future__ import annotations

import numpy as np


def solve(A: np.ndarray, b: np.ndarray) -> np.ndarray:
    """x with A x = b, for a square, non-singular A."""
    if A.shape == (2, 2):
        a, c = A[0]
        d, e = A[1]
        det = a * e - c * d
        return np.array([(e * b[0] - c * b[1]) / det, (a * b[1] - d * b[0]) / det])
    return np.linalg.solve(A, b)
