"""The compiled Cholesky factorisation and solves the operational-space law runs, and the
kernels' matrix view (mjforce.compiled.linalg, mjforce.compiled.kernel)."""

from __future__ import annotations

import numpy as np
import pytest

from mjforce.compiled.kernel import jit, matrix
from mjforce.compiled.linalg import cholesky_forward_into, cholesky_into, cholesky_solve_into


def test_the_cholesky_solve_is_numpy_s_to_rounding() -> None:
    rng = np.random.default_rng(3)
    for n in (1, 2, 3, 6, 7):
        for _ in range(20):
            M = rng.standard_normal((n, n))
            A = M @ M.T + 0.1 * np.eye(n)  # symmetric positive definite, up to ~1e3 in condition
            b, c = rng.standard_normal(n), rng.standard_normal(n)
            C, x, yb, yc = np.zeros((n, n)), np.empty(n), np.empty(n), np.empty(n)
            cholesky_into(A, C)
            lower = np.tril(C, -1) + np.diag(1.0 / np.diag(C))  # its diagonal holds the reciprocals
            np.testing.assert_allclose(lower @ lower.T, A, rtol=0, atol=1e-12 * np.abs(A).max())
            cholesky_solve_into(C, b, x)
            np.testing.assert_allclose(x, np.linalg.solve(A, b), rtol=1e-9, atol=1e-12)
            cholesky_forward_into(C, b, yb)  # half a solve: b^T A^-1 c = (C^-1 b) . (C^-1 c)
            cholesky_forward_into(C, c, yc)
            assert np.isclose(yb @ yc, b @ np.linalg.solve(A, c), rtol=1e-9, atol=1e-12)


@jit
def _fill(flat: np.ndarray, rows: int, cols: int, start: int) -> None:
    M = matrix(flat[start : start + rows * cols], rows, cols)
    for i in range(rows):
        for j in range(cols):
            M[i, j] += 10.0 * i + j


def test_the_matrix_view_is_numpy_s_reshape_of_the_same_memory() -> None:
    """matrix(v, r, c) reads and writes v's own floats, row by row, as v.reshape(r, c) does."""
    flat = np.arange(20.0)
    want = flat.copy()
    want[3:15].reshape(3, 4)[:] += 10.0 * np.arange(3)[:, None] + np.arange(4)
    _fill(flat, 3, 4, 3)
    np.testing.assert_array_equal(flat, want)  # outside the slice untouched, inside in place


def test_the_matrix_view_refuses_a_vector_of_another_size() -> None:
    """A slice past a vector's end is cut short; the view then says so, as reshape would."""
    with pytest.raises(ValueError, match="rows x cols"):
        _fill(np.arange(10.0), 3, 4, 3)
