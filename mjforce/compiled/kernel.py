"""Compiled per-step kernels: what a plugin hands the loop's fast path, and their shared tools.

A plugin's ``update()`` is its readable reference and the path every
third-party plugin takes. A built-in plugin also offers ``kernel()``: the same
update as a numba function

    step(bus, L, params, state) -> None

that reads its inputs from the step vector ``bus`` and writes its outputs
into it, at the offsets ``L`` of ``mjforce.compiled.signals.Layout`` (so one compiled
function serves any n and d), with its parameters and its state in two more
float64 arrays. When both plugins of a run offer one (and neither's
``update`` was replaced), the loop calls the kernels instead of ``update()``:
no Python objects are made per step. The built-in kernels, listed in
``mjforce.engine.dispatch``, are also fused with the loop's own compiled stages into
one call a step; any other kernel is called on its own, with the same result.

``terms`` names the model terms the kernel reads from the bus, which the loop
computes once per control step with Pinocchio and shares: "H" (mass matrix),
"J" (task rows of the tip Jacobian), "tip" (tip position), "g" (gravity) at
the measured q, all before the estimator; and "bias", C(q, v) v + g(q) at the
position and velocity the estimator wrote to Q_MODEL and V_MODEL in its last
step, computed with the others, before its next step.

Kernels are compiled with numba on first use and cached on disk
(``cache=True``), so only the first run after an install pays the compilation.
numba freezes the globals a kernel reads (the signal offsets of
``mjforce.compiled.signals``, say) and keys its cache on the kernel's own file only, so
the cache lives in a folder named for a hash of all of mjforce's sources
(``cache_dir()``): change any of them and every kernel is compiled afresh.
IEEE arithmetic is kept (no fastmath) so that a kernel and its reference agree
to rounding; ``error_model="numpy"`` makes a division by zero give inf or NaN,
which the loop's divergence check reports, instead of raising.
"""

from __future__ import annotations

import hashlib
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numba
import numpy as np
from numba import types
from numba.extending import intrinsic


def cache_dir() -> Path:
    """Where numba keeps mjforce's compiled kernels: <cache>/mjforce/numba-<hash of the sources>,
    <cache> being NUMBA_CACHE_DIR if set, else XDG_CACHE_HOME or ~/.cache."""
    package = Path(__file__).resolve().parent.parent  # mjforce/, with its subpackages
    roots = [package, package.parent / "estimators", package.parent / "controllers"]  # a checkout's plugins too
    digest = hashlib.sha1()
    for root in roots:
        for f in sorted(root.rglob("*.py")) if root.is_dir() else []:
            digest.update(str(f.relative_to(root)).encode())
            digest.update(f.read_bytes())
    base = os.environ.get("NUMBA_CACHE_DIR") or os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "mjforce" / f"numba-{digest.hexdigest()[:16]}"


numba.config.CACHE_DIR = str(cache_dir())  # before any kernel below is defined

#: the decorator of every per-step kernel
jit = numba.njit(cache=True, error_model="numpy", nogil=True)
#: ``jit`` for a small piece inlined into its callers (numba's IR): not compiled on its own. A
#: piece called with constants is otherwise compiled once for each (``arena.piece``, called with
#: each part's index, was compiled 18 times in a run: ~1.5 s of a first run's compiling)
inlined = numba.njit(cache=True, error_model="numpy", nogil=True, inline="always")

#: the model terms a kernel may ask the loop for: H, J, the tip, g at the measured q; the bias
#: C(q, v) v + g(q) at the estimator's (q, v); "kinematics", Pinocchio's joint placements from
#: which a task-space law assembles J, the tip, g and H itself (mjforce.world.tip_terms)
TERMS = frozenset({"H", "J", "tip", "g", "bias", "kinematics"})


@intrinsic
def pointer(typingctx, address, like):
    """The address (an int64) as a pointer to values of ``like``'s type."""
    sig = types.CPointer(like)(types.int64, like)

    def codegen(context, builder, signature, args):
        return builder.inttoptr(args[0], context.get_value_type(signature.return_type))

    return sig, codegen


@inlined
def matrix(v: np.ndarray, rows: int, cols: int) -> np.ndarray:
    """A contiguous float64 vector (a plain slice of one) as a rows x cols matrix, row by row: a
    view, as ``v.reshape(rows, cols)`` gives, without numba's reshape, which is a call (20-25 ns,
    a tenth of a 6 x 6 Cholesky factorisation and solve; measured on this machine). Its size is
    checked as reshape's is (a slice past a vector's end is cut short, not refused)."""
    if v.shape[0] != rows * cols:
        raise ValueError("matrix: the vector does not hold rows x cols floats")
    return numba.carray(pointer(v.ctypes.data, 0.0), (rows, cols))


@dataclass(frozen=True)
class Kernel:
    """A plugin's compiled step with its parameters and its state (fresh for each run)."""

    step: Callable[..., None]
    params: np.ndarray
    state: np.ndarray
    terms: frozenset[str] = frozenset()

    def __post_init__(self) -> None:
        unknown = set(self.terms) - TERMS
        if unknown:
            raise ValueError(f"unknown model terms {sorted(unknown)}; known: {sorted(TERMS)}")


@jit
def solve_into(A: np.ndarray, b: np.ndarray, x: np.ndarray, work: np.ndarray) -> None:
    """x = A^-1 b for a small square A (Gaussian elimination with partial pivoting, no allocation).

    ``work`` holds at least n (n + 1) floats; A and b are not changed.
    """
    n = b.shape[0]
    M = matrix(work[: n * (n + 1)], n, n + 1)
    for i in range(n):
        for j in range(n):
            M[i, j] = A[i, j]
        M[i, n] = b[i]
    for c in range(n):
        p = c
        for r in range(c + 1, n):
            if abs(M[r, c]) > abs(M[p, c]):
                p = r
        if p != c:
            for j in range(c, n + 1):
                M[c, j], M[p, j] = M[p, j], M[c, j]
        for r in range(c + 1, n):
            f = M[r, c] / M[c, c]
            for j in range(c, n + 1):
                M[r, j] -= f * M[c, j]
    for i in range(n - 1, -1, -1):
        s = M[i, n]
        for j in range(i + 1, n):
            s -= M[i, j] * x[j]
        x[i] = s / M[i, i]


@jit
def transpose_solve_into(Jt: np.ndarray, b: np.ndarray, out: np.ndarray, work: np.ndarray) -> None:
    """out (d) with J^T out = b (n), J the d x n task rows: solved if square, in the least-squares
    sense (J J^T) out = J b if n > d; the task-space force whose joint torque is b.

    ``work`` holds at least e e + e + e (e + 1) floats, e = max(n, d); J and b are not changed.
    """
    d, n = Jt.shape
    e = max(n, d)
    sq = matrix(work[: e * e], e, e)
    rhs = work[e * e : e * e + e]
    rest = work[e * e + e :]
    if d == n:
        for i in range(n):
            for j in range(n):
                sq[i, j] = Jt[j, i]
        solve_into(sq[:n, :n], b, out[:d], rest)
    else:
        for a in range(d):
            acc = 0.0
            for j in range(n):
                acc += Jt[a, j] * b[j]
            rhs[a] = acc
            for c in range(d):
                acc = 0.0
                for j in range(n):
                    acc += Jt[a, j] * Jt[c, j]
                sq[a, c] = acc
        solve_into(sq[:d, :d], rhs[:d], out[:d], rest)


def transpose_solve_work(n: int, d: int) -> int:
    """The floats of work ``transpose_solve_into`` needs."""
    e = max(n, d)
    return e * e + e + e * (e + 1)


@jit
def part(bus: np.ndarray, L: np.ndarray, signal: int, size: int) -> np.ndarray:
    """The signal's slice of the step vector (a view: writing to it writes the bus)."""
    a = L[signal]
    return bus[a : a + size]
