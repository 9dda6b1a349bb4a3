"""A task-space law's model terms, J, the tip, g(q) and H(q), from one Pinocchio call.

A task-space law needs J, the tip and g(q) at every control step (the operational-space law H
too). Pinocchio computes each in well under a microsecond, but every call from Python costs
0.3-0.5 us of its own, and in the loop about twice that (measured with the loop's bench cases:
g(q) as one more call made a control step at control = physics 1.1 us, 9 %, dearer). One call,
``pin.forwardKinematics``, places every joint (R_j, o_j in the world); for a chain of hinges the
terms follow from the placements by the textbook formulas (Siciliano et al., Robotics:
Modelling, Planning and Control, 2009, sec. 3.1 and 7.2), done here in compiled code:

    w_j     = R_j a_j                                  joint j's axis in the world (a_j in its frame)
    c_i     = R_i l_i + o_i                            body i's centre of mass (l_i in its frame), m
    p       = R_t p_f + o_t                            the tip (frame offset p_f on joint t), m
    J[:, j] = s_tj w_j x (p - o_j)                     tip Jacobian, m/rad (s_ij = 1 if joint j
                                                       moves body i, else 0)
    g_j     = -sum_i s_ij m_i (w_j x (c_i - o_j)) . g_0             gravity torque, N m
    H_jk    = sum_i s_ij s_ik [m_i (w_j x (c_i - o_j)) . (w_k x (c_i - o_k))
                               + w_j . R_i I_i R_i^T w_k]           mass matrix, kg m^2

(m_i, I_i body i's mass and inertia about its centre of mass, g_0 the gravity vector.) They
agree with Pinocchio's computeFrameJacobian, frame placement, computeGeneralizedGravity and crba
to rounding (tests/test_tip_terms.py), not to the bit: the laws that use them
(``mjforce.controllers.task_space``) use them on every loop path, so each path gives the same
bits. The kinematics vector (``kinematics``: the loop's KIN signal) is each joint's [R_j column
by column, o_j], joint by joint: 12 n floats.
"""

from __future__ import annotations

import ctypes

import numpy as np
import pinocchio as pin

from mjforce.compiled.kernel import inlined
from mjforce.world.dynamics import Dynamics

#: Pinocchio's hinges (one angle about a fixed axis of the joint's frame)
HINGES = ("JointModelRX", "JointModelRY", "JointModelRZ", "JointModelRevoluteUnaligned")
#: constants before the joints': [H wanted (0/1), g_0 (3), p_f (3), t]
HEAD = 8
#: per joint: [a_j (3), m_j, l_j (3), I_j (9, row by row)]
PER_JOINT = 16


@inlined
def size(n: int) -> int:
    """Floats of the kinematics vector for n joints (the KIN signal's, mjforce.compiled.signals)."""
    return 12 * n


@inlined
def terms_size(n: int, d: int) -> int:
    """Floats of what ``assemble`` writes and works in: J, the tip, g, H, then its work (the
    TIP_TERMS signal's)."""
    return d * n + d + n + n * n + 12 * n


@inlined
def constants_size(n: int) -> int:
    """Floats of ``constants`` for n joints: the head, the joints', then s (n x n, row i body i)."""
    return HEAD + PER_JOINT * n + n * n


def views(dyn: Dynamics) -> np.ndarray:
    """The kinematics vector as a view of Pinocchio's data (the joints' placements, which
    ``pin.forwardKinematics`` updates in place)."""
    d, n = dyn.data, dyn.n
    first = d.oMi[1].rotation
    view = np.ctypeslib.as_array((ctypes.c_double * size(n)).from_address(first.ctypes.data))
    for j in range(1, n + 1):  # each placement where the view has it, 12 floats apart
        R, o = d.oMi[j].rotation, d.oMi[j].translation
        if R.ctypes.data != first.ctypes.data + 96 * (j - 1) or o.ctypes.data != R.ctypes.data + 72 \
                or not R.flags.f_contiguous:  # fmt: skip
            raise RuntimeError("Pinocchio's placements are not laid out as mjforce.world.tip_terms expects")
    return view


def compute(dyn: Dynamics, q: np.ndarray) -> None:
    """Pinocchio's placements at q into its data (what ``views`` sees): the one call."""
    pin.forwardKinematics(dyn.model, dyn.data, q)


def kinematics(dyn: Dynamics, q: np.ndarray) -> np.ndarray:
    """The kinematics vector at q (a new array)."""
    compute(dyn, q)
    return views(dyn).copy()


def constants(dyn: Dynamics, want_H: bool) -> np.ndarray:
    """What ``assemble`` needs besides the kinematics (``constants_size``), from the model the
    plugins see (with its errors)."""
    m, n = dyn.model, dyn.n
    frame = m.frames[m.getFrameId(dyn.tip_frame)]
    if m.njoints != n + 1 or m.nq != n:
        raise ValueError("mjforce.world.tip_terms needs a chain of n one-angle joints")
    head = [float(want_H), *m.gravity.linear, *frame.placement.translation, frame.parentJoint - 1]
    joints, support = [], np.zeros((n, n))
    data = m.createData()
    pin.computeJointJacobians(m, data, pin.neutral(m))
    for j in range(1, n + 1):
        if m.joints[j].shortname() not in HINGES:
            raise ValueError(f"mjforce.world.tip_terms: joint {m.names[j]!r} is not a hinge")
        axis = data.oMi[j].rotation.T @ data.J[3:, m.joints[j].idx_v]  # its world axis, in its own frame
        inertia = m.inertias[j]
        joints += [*axis, inertia.mass, *inertia.lever, *np.asarray(inertia.inertia).ravel()]
        for k in m.supports[j]:
            if k > 0:
                support[j - 1, k - 1] = 1.0
    return np.concatenate([head, joints, support.ravel()])


@inlined  # into the laws' kernels (and compiled on its own for update())
def assemble(
    kin: np.ndarray, consts: np.ndarray, J: np.ndarray, tip: np.ndarray, g: np.ndarray, H: np.ndarray,
    work: np.ndarray,
) -> None:  # fmt: skip
    """J (d x n), the tip's d coordinates, g (n) and, if the constants ask, H (n x n) from the
    kinematics (module docstring). ``work`` holds at least 12 n floats. (Flat indices, no
    reshape: numba's reshape is a call, a fifth of this function's time.)"""
    d, n = J.shape
    w, c, a, b = 0, 3 * n, 6 * n, 9 * n  # in work, 3 floats per joint: w_j, c_j, then H's two
    s = HEAD + PER_JOINT * n  # s_ij at consts[s + n i + j]
    for j in range(n):  # w_j = R_j a_j, c_j = R_j l_j + o_j (R_j column by column in kin)
        r, k = 12 * j, HEAD + PER_JOINT * j
        for x in range(3):
            work[w + 3 * j + x] = (
                kin[r + x] * consts[k] + kin[r + 3 + x] * consts[k + 1] + kin[r + 6 + x] * consts[k + 2]
            )
            work[c + 3 * j + x] = (kin[r + x] * consts[k + 4] + kin[r + 3 + x] * consts[k + 5]
                                   + kin[r + 6 + x] * consts[k + 6] + kin[r + 9 + x])  # fmt: skip
    t = int(consts[7])
    r = 12 * t
    p0 = kin[r] * consts[4] + kin[r + 3] * consts[5] + kin[r + 6] * consts[6] + kin[r + 9]
    p1 = kin[r + 1] * consts[4] + kin[r + 4] * consts[5] + kin[r + 7] * consts[6] + kin[r + 10]
    p2 = kin[r + 2] * consts[4] + kin[r + 5] * consts[5] + kin[r + 8] * consts[6] + kin[r + 11]
    tip[0] = p0
    if d > 1:
        tip[1] = p1
    if d > 2:
        tip[2] = p2
    g0x, g0y, g0z = consts[1], consts[2], consts[3]
    for j in range(n):
        o, wj = 12 * j + 9, w + 3 * j
        wx, wy, wz = work[wj], work[wj + 1], work[wj + 2]
        ex, ey, ez = p0 - kin[o], p1 - kin[o + 1], p2 - kin[o + 2]
        st = consts[s + n * t + j]
        J[0, j] = st * (wy * ez - wz * ey)
        if d > 1:
            J[1, j] = st * (wz * ex - wx * ez)
        if d > 2:
            J[2, j] = st * (wx * ey - wy * ex)
        acc = 0.0
        for i in range(n):  # the bodies joint j moves
            if consts[s + n * i + j] != 0.0:
                m, ci = consts[HEAD + PER_JOINT * i + 3], c + 3 * i
                ex, ey, ez = work[ci] - kin[o], work[ci + 1] - kin[o + 1], work[ci + 2] - kin[o + 2]
                acc += m * ((wy * ez - wz * ey) * g0x + (wz * ex - wx * ez) * g0y + (wx * ey - wy * ex) * g0z)
        g[j] = -acc
    if consts[0] == 0.0:
        return
    for j in range(n):
        for u in range(n):
            H[j, u] = 0.0
    for i in range(n):  # body by body: its centre's linear Jacobian (a_j) and R_i I_i R_i^T w_j (b_j)
        k, ci, r = HEAD + PER_JOINT * i, c + 3 * i, 12 * i
        m = consts[k + 3]
        # its inertia in the world, R_i I_i R_i^T, once (I_i row by row in consts, R_i by columns in kin)
        R00, R10, R20, R01, R11, R21, R02, R12, R22 = (kin[r], kin[r + 1], kin[r + 2], kin[r + 3], kin[r + 4],
                                                       kin[r + 5], kin[r + 6], kin[r + 7], kin[r + 8])  # fmt: skip
        I00, I01, I02, I11, I12, I22 = consts[k + 7], consts[k + 8], consts[k + 9], consts[k + 11], consts[k + 12], \
            consts[k + 15]  # fmt: skip
        # T = R I (rows of R times I's columns), then W = T R^T (symmetric: its upper triangle)
        T00, T01, T02 = R00 * I00 + R01 * I01 + R02 * I02, R00 * I01 + R01 * I11 + R02 * I12, \
            R00 * I02 + R01 * I12 + R02 * I22  # fmt: skip
        T10, T11, T12 = R10 * I00 + R11 * I01 + R12 * I02, R10 * I01 + R11 * I11 + R12 * I12, \
            R10 * I02 + R11 * I12 + R12 * I22  # fmt: skip
        T20, T21, T22 = R20 * I00 + R21 * I01 + R22 * I02, R20 * I01 + R21 * I11 + R22 * I12, \
            R20 * I02 + R21 * I12 + R22 * I22  # fmt: skip
        W00, W01, W02 = T00 * R00 + T01 * R01 + T02 * R02, T00 * R10 + T01 * R11 + T02 * R12, \
            T00 * R20 + T01 * R21 + T02 * R22  # fmt: skip
        W11, W12, W22 = T10 * R10 + T11 * R11 + T12 * R12, T10 * R20 + T11 * R21 + T12 * R22, \
            T20 * R20 + T21 * R21 + T22 * R22  # fmt: skip
        cx, cy, cz = work[ci], work[ci + 1], work[ci + 2]
        for j in range(n):
            if consts[s + n * i + j] == 0.0:
                continue
            o, wj, aj, bj = 12 * j + 9, w + 3 * j, a + 3 * j, b + 3 * j
            wx, wy, wz = work[wj], work[wj + 1], work[wj + 2]
            ex, ey, ez = cx - kin[o], cy - kin[o + 1], cz - kin[o + 2]
            work[aj], work[aj + 1], work[aj + 2] = wy * ez - wz * ey, wz * ex - wx * ez, wx * ey - wy * ex
            work[bj] = W00 * wx + W01 * wy + W02 * wz
            work[bj + 1] = W01 * wx + W11 * wy + W12 * wz
            work[bj + 2] = W02 * wx + W12 * wy + W22 * wz
        for j in range(n):
            if consts[s + n * i + j] == 0.0:
                continue
            aj, bj = a + 3 * j, b + 3 * j
            ax, ay, az, bx, by, bz = work[aj], work[aj + 1], work[aj + 2], work[bj], work[bj + 1], work[bj + 2]
            for u in range(j, n):
                if consts[s + n * i + u] != 0.0:
                    au, wu = a + 3 * u, w + 3 * u
                    H[j, u] += m * (ax * work[au] + ay * work[au + 1] + az * work[au + 2]) \
                        + work[wu] * bx + work[wu + 1] * by + work[wu + 2] * bz  # fmt: skip
    for j in range(n):
        for u in range(j + 1, n):
            H[u, j] = H[j, u]
