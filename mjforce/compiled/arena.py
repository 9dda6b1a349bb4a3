"""A run's compiled memory: its small arrays as parts of one vector, and one view of MuJoCo's.

Calling a numba function from Python costs 0.15-0.2 us, plus 0.06-0.09 us
for every array it is handed (numba checks and unpacks each one; measured on
this machine), which at control = physics was a third of a control step. So
the loop hands its compiled stages two vectors instead of twenty arrays:

- the **arena**: the step vector, the plugins' parameters and states, the
  sensor and actuator models', the surface's, the metrics' sums and the
  run's settings, each a part of one float64 vector, found by ``where``
  (part i is ``data[where[i]:where[i + 1]]``). The arrays Python code keeps
  are views of it, so both sides read and write the same memory.
- a **view of MuJoCo's data**: MuJoCo keeps every fixed-size array of an
  ``MjData`` (qpos, qvel, ctrl, sensordata, site_xpos, xanchor, ...) in one
  buffer, so one float64 view spanning the arrays a stage reads covers them
  all, each at a fixed offset.
"""

from __future__ import annotations

import ctypes
from collections.abc import Sequence
from dataclasses import dataclass

import mujoco
import numba
import numpy as np

from mjforce.compiled.kernel import inlined, pointer


@dataclass(frozen=True)
class Arena:
    """Parts of one float64 vector: part i is ``data[where[i]:where[i + 1]]``."""

    data: np.ndarray
    where: np.ndarray  #: int64, len(parts) + 1

    def view(self, i: int) -> np.ndarray:
        return self.data[int(self.where[i]) : int(self.where[i + 1])]


def pack(parts: Sequence[np.ndarray]) -> Arena:
    """One vector holding copies of the parts (float64, flattened), in order."""
    sizes = [int(np.asarray(p).size) for p in parts]
    where = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
    data = np.empty(int(where[-1]))
    for i, p in enumerate(parts):
        data[where[i] : where[i + 1]] = np.asarray(p, dtype=float).ravel()
    return Arena(data, where)


@inlined
def piece(data: np.ndarray, where: np.ndarray, i: int) -> np.ndarray:
    """Part i of an arena's vector (a view), in compiled code."""
    return data[where[i] : where[i + 1]]


def mujoco_view(d: mujoco.MjData, arrays: Sequence[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """(view, offsets): one float64 view of MuJoCo's data buffer spanning the given arrays (views
    of ``d``'s float64 fields), and where each starts in it. The view is valid while ``d`` lives
    (the loop keeps it); each array is checked to be the view's slice at its offset."""
    starts = [a.ctypes.data for a in arrays]
    base = min(starts)
    end = max(a.ctypes.data + a.nbytes for a in arrays)
    if (
        end - base > d.nbuffer
        or any((s - base) % 8 for s in starts)
        or any(a.dtype != np.float64 or not a.flags.c_contiguous for a in arrays)
    ):
        raise RuntimeError("MuJoCo's arrays are not in one float64 buffer: cannot view them as one")
    view = np.ctypeslib.as_array((ctypes.c_double * ((end - base) // 8)).from_address(base))
    offsets = np.array([(s - base) // 8 for s in starts], dtype=np.int64)
    for a, o in zip(arrays, offsets, strict=True):
        if not np.shares_memory(view[o : o + a.size], a) or view[o : o + a.size].ctypes.data != a.ctypes.data:
            raise RuntimeError("MuJoCo's arrays are not where the view puts them")
    return view, offsets


# -- the arrays of a run by address ---------------------------------------------------------------
# Each array handed to a compiled function costs 0.06-0.09 us a call (above); the whole step
# (``mjforce.engine.compiled_stages.advance``) takes its eight long-lived arrays as one table of
# addresses and shapes instead (``table``), and makes them into arrays again inside, for free.
# The arrays must outlive every call: the run's ``Stages`` holds them.

#: a table's rows: the arena, the table of parts, the offsets and the observer's offsets, the
#: view of MuJoCo's data, Pinocchio's tip position (its frame's placement, which Pinocchio
#: updates in place; empty if not asked for) (1-d: address, length), the references, the noise
#: and the record (2-d: address, rows, columns), then the kinematics a task-space law reads,
#: also where Pinocchio keeps them (``mjforce.world.tip_terms.views``; empty if not asked for)
T_ARENA, T_WHERE, T_L, T_L_OBS, T_MJ, T_TIP, T_REFS, T_NOISE, T_REC, T_KIN = range(10)
TABLE_WIDTH = 3


def table(arrays: Sequence[np.ndarray]) -> np.ndarray:
    """The table of addresses and shapes of the arrays (C-ordered, float64 or int64, 1-d or
    2-d), in the order above (an empty array: address 0)."""
    out = np.zeros((len(arrays), TABLE_WIDTH), dtype=np.int64)
    for r, a in enumerate(arrays):
        if not a.flags.c_contiguous or a.dtype not in (np.float64, np.int64) or a.ndim > 2:
            raise ValueError("a table holds C-ordered float64 or int64 arrays of 1 or 2 dimensions")
        out[r, 0] = a.ctypes.data if a.size else 0
        out[r, 1 : 1 + a.ndim] = a.shape
    return out


@inlined
def f64(t: np.ndarray, r: int) -> np.ndarray:
    """Row r of a table as the 1-d float64 array it describes."""
    return numba.carray(pointer(t[r, 0], 0.0), t[r, 1])


@inlined
def i64(t: np.ndarray, r: int) -> np.ndarray:
    """Row r of a table as the 1-d int64 array it describes."""
    return numba.carray(pointer(t[r, 0], t[r, 0]), t[r, 1])


@inlined
def f64_2d(t: np.ndarray, r: int) -> np.ndarray:
    """Row r of a table as the 2-d float64 array it describes."""
    return numba.carray(pointer(t[r, 0], 0.0), (t[r, 1], t[r, 2]))
