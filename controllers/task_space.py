"""What the task-space force laws share: the tip's errors, the force loop, J^T, the null space.

The five laws of this folder beside the paper's (impedance, admittance, parallel, osc-hybrid,
explicit-force) act on the tip in task space (d = 2 for the planar arm, 3 for the UR5), with

    e     = x(q) - x_d            the tip's position error, m (x from the model at the measured q)
    v     = J(q) qdot^            the tip's velocity from the scheme's velocity estimate, m/s
    edot  = v - J(q) qd_dot       the velocity error, m/s
    n                             the unit outward normal the controller is given (its source)
    P_t   = I - n n^T             the projection onto the tangent plane

and a force f (the source's: the sensor or an estimate, N, >= 0 when pressing) against the
desired force f_d. The arm presses along -n: a task-space force F (N, on the surface) is the
joint torque J^T F, and g^(q) holds the arm's weight (the plugins' model, with its errors).

On a robot with more joints than task coordinates (the UR5: n = 6, d = 3) the task leaves
n - d joints free; a joint PD towards the plan's joints, projected into the null space of J,
holds them (the tool's orientation on the UR5):

    tau_0 = -s (K_null (q - qd) + D_null (qdot^ - qd_dot)),    tau += (I - J^T J^+T) tau_0

with the kinematic J^+ = J^T (J J^T)^-1 (statically, tau_0 then makes no force at the tip) and
s the joint's damping-limit factor (controllers/joint_gains.py: ``damping_limit``, off by default,
s = 1), which the laws' parameters carry after their own (``null_space_scale``).

The force integrals (impedance's reference adaptation, the force PI of parallel, osc-hybrid and
explicit-force) pause while the force seen is under a tenth of the desired one
(``integrate_force_error``): a loop integrating f_d - f against a force it cannot see (contact
lost, or an estimate not yet there: GPI's clutch holds its force near zero for the first tens of
ms) winds up, and the tip meets the surface with what it has stored (78 N at the Panda's and the
xArm's start against 20 N desired; a 2.7 kN re-impact on the xArm: docs/robots.md). The paper's
hybrid law keeps its eq. (34) as written.

Each law's body is one compiled function over plain arrays. Its plugin's ``update()`` calls it
with the model's terms (``TaskSpaceController``) and its kernel with the step vector's
(``inputs``), so that the two paths give the same bits from one text; tests/test_controllers.py
checks each body against the law written again with numpy. J, the tip, g^(q) and (for the
operational-space law) H come on both paths from one Pinocchio call, the joints' placements,
assembled by the same compiled function (``mjforce.world.tip_terms``), not from two to four
calls; the constants that takes follow the law's parameters.
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np

from mjforce.compiled.kernel import inlined
from mjforce.compiled.linalg import pinv_times
from mjforce.controllers.joint_gains import damping_scale
from mjforce.plugins import ControlInput, Controller, ControllerContext, Kernel, dot, jit, matrix
from mjforce.plugins import signals as S
from mjforce.world import tip_terms


def scratch_size(n: int, d: int) -> int:
    """Floats of scratch a law may use (``errors``, the solves' work, the null space's)."""
    e = max(n, d)
    return 8 * d + 4 * n + 2 * n * d + 2 * d * d + 2 * e * (e + 1)


@inlined
def inputs(bus: np.ndarray, L: np.ndarray, params: np.ndarray):
    """The step vector's parts a task-space law reads and the torque it writes, as views; J,
    the tip, g (and H if the law needs it) assembled from the kinematics into TIP_TERMS first
    (with the constants at the end of the law's parameters: ``tip_terms.assemble``)."""
    n, d = L[S.N_JOINTS], L[S.DIM]
    a = L[S.TIP_TERMS]
    J, tip, g = matrix(bus[a : a + d * n], d, n), bus[a + d * n : a + d * n + d], bus[a + d * n + d : a + d * n + d + n]
    a += d * n + d + n
    H, work = matrix(bus[a : a + n * n], n, n), bus[a + n * n : a + n * n + 12 * n]
    kin = bus[L[S.KIN] : L[S.KIN] + tip_terms.size(n)]
    tip_terms.assemble(kin, params[params.shape[0] - tip_terms.constants_size(n) :], J, tip, g, H, work)
    return (
        bus[L[S.Q_MEAS] : L[S.Q_MEAS] + n],
        bus[L[S.QDOT_HAT] : L[S.QDOT_HAT] + n],
        bus[L[S.QD] : L[S.QD] + n],
        bus[L[S.QD_DOT] : L[S.QD_DOT] + n],
        bus[L[S.QD_DDOT] : L[S.QD_DDOT] + n],
        bus[L[S.XD] : L[S.XD] + d],
        tip,
        J,
        H,
        g,
        bus[L[S.NORMAL_USED] : L[S.NORMAL_USED] + d],
        bus[L[S.F_USED]],
        bus[L[S.F_D]],
        bus[L[S.TAU] : L[S.TAU] + n],
    )


@jit
def errors(
    tip: np.ndarray, xd: np.ndarray, J: np.ndarray, qdot: np.ndarray, qd_dot: np.ndarray, work: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(e, v, edot) of the module docstring, in work's first 3 d floats."""
    d, n = J.shape
    e, v, edot = work[:d], work[d : 2 * d], work[2 * d : 3 * d]
    for a in range(d):
        e[a] = tip[a] - xd[a]
        acc_v = 0.0
        acc_d = 0.0
        for j in range(n):
            acc_v += J[a, j] * qdot[j]
            acc_d += J[a, j] * qd_dot[j]
        v[a] = acc_v
        edot[a] = acc_v - acc_d
    return e, v, edot


@jit
def tangent(normal: np.ndarray, x: np.ndarray, out: np.ndarray) -> np.ndarray:
    """P_t x = x - n (n . x), into out."""
    s = dot(normal, x)
    for a in range(normal.shape[0]):
        out[a] = x[a] - normal[a] * s
    return out


#: the fraction of the desired force under which a force integral pauses (no contact seen)
SEEN = 0.1


@jit
def integrate_force_error(f: float, f_d: float, state: np.ndarray, i: int, dt: float) -> None:
    """state[i] += (f_d - f) dt (N s), by the rectangle rule with the current sample (as the
    paper's eq. 34), but not while the force seen is under a tenth of the desired one: a force
    loop that sees no contact, lost or not yet estimated (GPI's clutch, eqs. 21-22, holds its
    estimate near zero for the first tens of ms), must not wind up against it (module docstring)."""
    if f >= SEEN * f_d:
        state[i] += (f_d - f) * dt


@jit
def force_pi(f: float, f_d: float, state: np.ndarray, i: int, kP: float, kI: float, dt: float) -> float:
    """The force loop's command f_d + kP (f_d - f) + kI int (f_d - f) dt, N; the integral (N s) in
    state[i] (``integrate_force_error``)."""
    integrate_force_error(f, f_d, state, i, dt)
    return f_d + kP * (f_d - f) + kI * state[i]


@jit
def joint_torque(J: np.ndarray, F: np.ndarray, g: np.ndarray, tau: np.ndarray) -> None:
    """tau = J^T F + g^(q)."""
    d, n = J.shape
    for j in range(n):
        acc = 0.0
        for a in range(d):
            acc += J[a, j] * F[a]
        tau[j] = acc + g[j]


@jit
def posture_torque(
    q: np.ndarray, qdot: np.ndarray, qd: np.ndarray, qd_dot: np.ndarray, K0: float, D0: float, scale: np.ndarray,
    tau0: np.ndarray,
) -> None:  # fmt: skip
    """tau_0 = -s (K0 (q - qd) + D0 (qdot^ - qd_dot)), per joint (module docstring)."""
    for j in range(q.shape[0]):
        tau0[j] = (-K0 * (q[j] - qd[j]) - D0 * (qdot[j] - qd_dot[j])) * scale[j]


def null_space_scale(config: object, context: ControllerContext) -> np.ndarray:
    """The joints' damping-limit factors s for the null space's D_null (controllers/joint_gains.py)."""
    return damping_scale(np.full(context.n, config.D_null), context, config.damping_limit)


@jit
def add_null_space(
    J: np.ndarray,
    q: np.ndarray,
    qdot: np.ndarray,
    qd: np.ndarray,
    qd_dot: np.ndarray,
    K0: float,
    D0: float,
    scale: np.ndarray,
    tau: np.ndarray,
    work: np.ndarray,
) -> None:
    """tau += (I - J^T J^+T) tau_0, tau_0 = ``posture_torque`` (module docstring); nothing if J is
    square (no joint is left free)."""
    d, n = J.shape
    if n == d:
        return
    tau0, Jtau0, back = work[:n], work[n : n + d], work[n + d : 2 * n + d]
    posture_torque(q, qdot, qd, qd_dot, K0, D0, scale, tau0)
    for a in range(d):  # J^+T tau_0 = (J J^T)^-1 J tau_0; J^T of it = J^T (J J^T)^-1 (J tau_0)
        acc = 0.0
        for j in range(n):
            acc += J[a, j] * tau0[j]
        Jtau0[a] = acc
    pinv_times(J, Jtau0, back, work[2 * n + d :])
    for j in range(n):
        tau[j] += tau0[j] - back[j]


class TaskSpaceController(Controller):
    """A task-space force law: the plugin around one compiled body (module docstring).

    A subclass sets ``law`` (its body: ``law(params, state, q, qdot, qd, qd_dot, qd_ddot, xd,
    tip, J, H, g, normal, f, f_d, tau)``), ``step`` (its kernel: the body on ``inputs(bus, L,
    params)``), ``needs_H`` if the body reads H, and makes ``params()`` and ``state_size()``.
    """

    needs_force = True
    needs_normal = True
    #: not yet: along the normal a force law has no position loop for the approach, and its tip
    #: reference is the plan's, which the phases do not move
    whole_tasks = False
    law: ClassVar = None
    step: ClassVar = None
    #: J, the tip, g and H from the kinematics (mjforce.world.tip_terms): one Pinocchio call
    terms: ClassVar[frozenset[str]] = frozenset({"kinematics"})
    needs_H: ClassVar[bool] = False

    def __init__(self, config: object, context: ControllerContext) -> None:
        super().__init__(config, context)
        # the body's parameters, then what assembles its model terms (mjforce.world.tip_terms)
        self._constants = tip_terms.constants(context.dynamics, type(self).needs_H)
        self._kinematics = tip_terms.views(context.dynamics)  # once: Pinocchio updates it in place
        self._params = np.concatenate([self.params(), self._constants])
        self.reset()

    def params(self) -> np.ndarray:
        """The body's parameters, control period first (s)."""
        raise NotImplementedError

    def state_size(self) -> int:
        """Floats of the law's own state (integrals), before the scratch."""
        raise NotImplementedError

    def fresh_state(self) -> np.ndarray:
        return np.zeros(self.state_size() + scratch_size(self.context.n, self.context.task_dim))

    def reset(self) -> None:
        self._state = self.fresh_state()

    def update(self, u: ControlInput) -> np.ndarray:
        if u.force_N is None or u.normal is None:
            raise ValueError(f"the {type(self).__name__} law needs a contact force and a surface normal")
        dyn, d, n = self.context.dynamics, self.context.task_dim, self.context.n
        J, tip, g, H = np.empty((d, n)), np.empty(d), np.empty(n), np.full((n, n), np.nan)
        tip_terms.compute(dyn, u.q)
        tip_terms.assemble(self._kinematics, self._constants, J, tip, g, H, np.empty(12 * n))
        tau = np.empty(n)
        r = u.ref
        type(self).law(self._params, self._state, u.q, u.qdot, r.qd, r.qd_dot, r.qd_ddot, r.xd[:d], tip, J, H, g,
                       np.ascontiguousarray(u.normal), float(u.force_N), float(r.force_N), tau)  # fmt: skip
        return tau

    def kernel(self) -> Kernel:
        return Kernel(type(self).step, self._params.copy(), self.fresh_state(), self.terms)
