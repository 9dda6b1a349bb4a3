"""The compiled Cholesky factorisation and solve the operational-space law runs (mjforce.compiled.linalg)."""

from __future__ import annotations

import numpy as np

from mjforce.compiled.linalg import cholesky_into, cholesky_solve_into


def test_the_cholesky_solve_is_numpy_s_to_rounding() -> None:
    rng = np.random.default_rng(3)
    for n in (1, 2, 3, 6, 7):
        for _ in range(20):
            M = rng.standard_normal((n, n))
            A = M @ M.T + 0.1 * np.eye(n)  # symmetric positive definite, up to ~1e3 in condition
            b = rng.standard_normal(n)
            C, x = np.zeros((n, n)), np.empty(n)
            cholesky_into(A, C)
            lower = np.tril(C, -1) + np.diag(1.0 / np.diag(C))  # its diagonal holds the reciprocals
            np.testing.assert_allclose(lower @ lower.T, A, rtol=0, atol=1e-12 * np.abs(A).max())
            cholesky_solve_into(C, b, x)
            np.testing.assert_allclose(x, np.linalg.solve(A, b), rtol=1e-9, atol=1e-12)
