"""Small dense algebra shared by the plugins' readable references and their compiled kernels.

numpy's reductions (``@``, ``dot``) sum in an order of their own (BLAS, SIMD);
these sum one term after the other, the order the kernels use, so that a
plugin's ``update()`` and its kernel agree to the last bit. Without that, the
stiff contact turns a last-bit difference in a torque into a visible one in
the contact force within a few hundred steps. The solve is the kernels' own
compiled Gaussian elimination (``mjforce.compiled.kernel.solve_into``).
"""

from __future__ import annotations

import numpy as np

from mjforce.compiled.kernel import jit, matrix, solve_into, transpose_solve_into, transpose_solve_work


@jit
def dot(a: np.ndarray, b: np.ndarray) -> float:
    """sum_i a_i b_i, term after term."""
    s = 0.0
    for i in range(a.shape[0]):
        s += a[i] * b[i]
    return s


@jit
def matvec(A: np.ndarray, x: np.ndarray) -> np.ndarray:
    """A x, each entry summed term after term."""
    out = np.empty(A.shape[0])
    for i in range(A.shape[0]):
        s = 0.0
        for j in range(A.shape[1]):
            s += A[i, j] * x[j]
        out[i] = s
    return out


@jit
def pinv_times(J: np.ndarray, x: np.ndarray, out: np.ndarray, work: np.ndarray) -> np.ndarray:
    """J^+ x = J^T (J J^T)^-1 x into out (n), for the d x n task rows J of full row rank: the
    joint motion of least norm that moves the tip by x. ``work`` holds d d + d + d (d + 1) floats."""
    d, n = J.shape
    JJt = matrix(work[: d * d], d, d)
    y = work[d * d : d * d + d]
    for a in range(d):
        for c in range(d):
            acc = 0.0
            for j in range(n):
                acc += J[a, j] * J[c, j]
            JJt[a, c] = acc
    solve_into(JJt, x, y, work[d * d + d :])
    for j in range(n):
        acc = 0.0
        for a in range(d):
            acc += J[a, j] * y[a]
        out[j] = acc
    return out


def solve(A: np.ndarray, b: np.ndarray) -> np.ndarray:
    """x with A x = b, for a small square, non-singular A."""
    A = np.ascontiguousarray(A, dtype=float)
    b = np.ascontiguousarray(b, dtype=float)
    n = b.shape[0]
    x = np.empty(n)
    solve_into(A, b, x, np.empty(n * (n + 1)))
    return x


def transpose_solve(J: np.ndarray, b: np.ndarray) -> np.ndarray:
    """w with J^T w = b (least squares if J has fewer rows than columns): the task-space force
    whose joint torque is b, as the kernels compute it."""
    J = np.ascontiguousarray(J, dtype=float)
    d, n = J.shape
    out = np.empty(d)
    transpose_solve_into(J, np.ascontiguousarray(b, dtype=float), out, np.empty(transpose_solve_work(n, d)))
    return out


@jit
def cholesky_into(A: np.ndarray, C: np.ndarray) -> None:
    """C (n x n, lower triangle; the upper left alone) with C C^T = A, for a symmetric positive
    definite A, its diagonal stored as reciprocals (the solves multiply: a division costs several
    products): one factorisation for several solves (``cholesky_solve_into``)."""
    n = A.shape[0]
    for i in range(n):
        for j in range(i + 1):
            s = A[i, j]
            for k in range(j):
                s -= C[i, k] * C[j, k]
            C[i, j] = 1.0 / np.sqrt(s) if i == j else s * C[j, j]


@jit
def cholesky_forward_into(C: np.ndarray, b: np.ndarray, y: np.ndarray) -> None:
    """y = C^-1 b, C A's factor (``cholesky_into``): half a solve, for the products b^T A^-1 c
    = (C^-1 b) . (C^-1 c)."""
    for i in range(b.shape[0]):
        s = b[i]
        for k in range(i):
            s -= C[i, k] * y[k]
        y[i] = s * C[i, i]


@jit
def cholesky_solve_into(C: np.ndarray, b: np.ndarray, x: np.ndarray) -> None:
    """x = A^-1 b from A's factor C (``cholesky_into``): C y = b, then C^T x = y, in x."""
    n = b.shape[0]
    cholesky_forward_into(C, b, x)
    for i in range(n - 1, -1, -1):
        s = x[i]
        for k in range(i + 1, n):
            s -= C[k, i] * x[k]
        x[i] = s * C[i, i]
