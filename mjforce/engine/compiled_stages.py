"""The compiled stages of one control step (numba), over the run's memory.

The stages of ``mjforce.engine.stages`` call these functions: this module holds
what compiles, that one what orchestrates (MuJoCo's and Pinocchio's calls, the
plugins' Python path, the verdict in words). Each function takes the run's memory
as two vectors (``mjforce.compiled.arena``: the arena of the run's own arrays,
its parts below, and one view of MuJoCo's data), because each array handed to a
compiled function costs about 0.09 us a call. With two built-in plugins,
``fused`` runs the model terms, the estimator, the sources, the controller and
the record as one call (the same functions in the same order, so the result is
the same to the bit: tests/test_fast_path.py), and ``advance`` a whole control step:
``fused``, the physics and the next step's sensors through MuJoCo's C API.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numba
import numpy as np

from mjforce.compiled import arena as ar
from mjforce.compiled import signals as S
from mjforce.compiled.arena import Arena, pack, piece
from mjforce.compiled.kernel import Kernel, inlined, jit, matrix, part
from mjforce.compiled.mujoco_c import call2
from mjforce.engine import dispatch, normals, phases
from mjforce.engine.config import FORCE_SOURCES, NORMAL_SOURCES, SimConfig
from mjforce.engine.metrics import CONTACT_GRACE_S, accumulate, accumulator
from mjforce.instruments.actuators import apply, command
from mjforce.instruments.sensors import measure
from mjforce.instruments.wrist import N_PARAMS as N_WRIST_PARAMS
from mjforce.instruments.wrist import compensated
from mjforce.world import joint_friction
from mjforce.world.height import place_proxy
from mjforce.world.surface import Surface, unit_normal

# the arena's parts (``mjforce.compiled.arena``), in this order
# (SURFACE is MuJoCo's, for the truth; ASSUMED the one the known-surface normal assumes)
(BUS, SURFACE, SENSORS, SENSOR_STATE, ACTUATORS, ACTUATOR_STATE, ACC, LOSS, COUNTS, CONTACT, SETTINGS,
 EST_PARAMS, EST_STATE, CTRL_PARAMS, CTRL_STATE, ASSUMED, OBS_PARAMS, OBS_STATE, JOINT_FRICTION,
 JOINT_FRICTION_STATE, PROXY, TASK, TASK_STATE, NORMAL_EST, NORMAL_EST_STATE, WRIST) = range(26)  # fmt: skip
N_PARTS = 26
#: after the parts' bounds, the table ``A`` holds where MuJoCo's arrays start in its view
#: (MJ_SENSOR -1: the contact is read from the contact list; MJ_MOCAP -1: no proxy surface;
#: MJ_FT, MJ_FT_R -1: no wrist sensor, else its six readings and its frame's rotation)
(MJ_QPOS, MJ_QVEL, MJ_TIP, MJ_ANCHORS, MJ_CTRL, MJ_QFRC, MJ_SENSOR, MJ_MOCAP_POS, MJ_MOCAP_QUAT, MJ_FT,
 MJ_FT_R) = range(N_PARTS + 1, N_PARTS + 12)  # fmt: skip
#: then MuJoCo's C API (``mjforce.compiled.mujoco_c``; 0: not bound) and what the physics stage
#: needs: the functions' and the model's and data's addresses, the physics steps after the
#: first, whether a lagging motor changes its torque at every physics step
C_FORWARD, C_STEP, C_STEP2, C_MODEL, C_DATA, C_MORE, C_LAG = range(N_PARTS + 12, N_PARTS + 19)
N_TABLE = N_PARTS + 19
#: the SETTINGS part: the run's numbers the compiled stages read (flags and modes as floats)
(
    DT,
    T_EVAL,
    VMAX,
    IDEAL,
    PHYSICS_DT,
    FROM_SENSOR,
    FORCE_MODE,
    NORMAL_MODE,
    PROJECT,
    T_END,
    WHOLE_TASK,
    HOOKS,
    FORCE_VECTOR,
    ENCODER,
) = range(14)
#: SETTINGS[HOOKS]'s bits: what ``friction`` has to do before each physics step (0: nothing)
HOOK_FRICTION, HOOK_PROXY, HOOK_IMPACT = 1, 2, 4
#: the contact sensor's width in MuJoCo's data (``mjforce.world.model.CONTACT_SENSOR_DATA``)
SENSOR_WIDTH = 11


def extras_of(cfg: SimConfig) -> np.ndarray | None:
    """What the compiled stages take as ``extras``: None for a run that uses none of a whole
    task's phases, a normal estimator (with the measured force's vector) and a freeform surface's
    proxy, so that numba prunes their code (``if extras is not None``) when it compiles the
    run's stages (about 6 s of a first run's 21 s of compiling); an empty array where one is used.
    The settings still say, at run time, which of them the run does."""
    used = bool(cfg.phases) or bool(cfg.proxy) or cfg.normal_source in normals.SOURCES
    return np.zeros(0) if used else None


@jit
def sense(arena: np.ndarray, A: np.ndarray, L: np.ndarray, mj: np.ndarray, noise: np.ndarray, k: int, i: int,
          extras: np.ndarray | None) -> None:  # fmt: skip
    """MuJoCo's truth into the step vector and the true normal at MuJoCo's tip point; then
    what the estimator sees, through the sensor models (``mjforce.instruments.sensors.measure``). The
    contact is MuJoCo's contact sensor's data (``mjforce.world.model.CONTACT_SENSOR_DATA``: found,
    the contact-frame force, dist), or the same filled in from the contact list (CONTACT)."""
    bus, s = piece(arena, A, BUS), piece(arena, A, SETTINGS)
    n, d = L[S.N_JOINTS], L[S.DIM]
    contact = mj[A[MJ_SENSOR] : A[MJ_SENSOR] + 5] if s[FROM_SENSOR] != 0.0 else piece(arena, A, CONTACT)
    bus[L[S.T]] = k * s[DT]
    active = contact[0] > 0.0
    bus[L[S.F]] = contact[1] if active else 0.0
    bus[L[S.PENETRATION]] = -contact[4] if active else 0.0
    bus[L[S.IN_CONTACT]] = 1.0 if active else 0.0
    q, qdot = part(bus, L, S.Q, n), part(bus, L, S.QDOT, n)
    for j in range(n):
        q[j], qdot[j] = mj[A[MJ_QPOS] + j], mj[A[MJ_QVEL] + j]
    x = part(bus, L, S.X, d)
    for a in range(d):
        x[a] = mj[A[MJ_TIP] + a]
    joints = part(bus, L, S.JOINTS, 3 * n)
    for j in range(3 * n):
        joints[j] = mj[A[MJ_ANCHORS] + j]
    surface = piece(arena, A, SURFACE)
    unit_normal(surface, x, part(bus, L, S.NORMAL, d))
    f_in = bus[L[S.F]]  # what the force sensor sees: the contact's normal force, or the wrist's compensated
    if A[MJ_FT] >= 0:
        f_in = compensated(piece(arena, A, WRIST), mj[A[MJ_FT] : A[MJ_FT] + 6], mj[A[MJ_FT_R] : A[MJ_FT_R] + 9],
                           noise[i, n + 1 : n + 7], k)  # fmt: skip
    enc = A[MJ_QPOS] + int(s[ENCODER])  # the encoders: on the links, or on elastic joints' motors
    measure(bus, L, piece(arena, A, SENSORS), piece(arena, A, SENSOR_STATE), noise, i, mj[enc : enc + n], f_in)
    if extras is not None:
        force_vector(arena, A, L, mj, contact)


@jit
def force_vector(arena: np.ndarray, A: np.ndarray, L: np.ndarray, mj: np.ndarray, contact: np.ndarray) -> None:
    """F_MEAS_VEC, for a normal estimator (``sense``, after the sensor models)."""
    bus, s = piece(arena, A, BUS), piece(arena, A, SETTINGS)
    d = L[S.DIM]
    active = contact[0] > 0.0
    # the measured force as a vector: the measured normal force's share of the true vector, whose
    # direction the contact frame gives (f_n n + f_t1 t1 + f_t2 n x t1, on the tip)
    if s[FORCE_VECTOR] == 0.0:  # no normal estimator reads it
        return
    vec = part(bus, L, S.F_MEAS_VEC, d)
    vec[:] = np.nan
    if A[MJ_FT] >= 0:  # the wrist's compensated vector, scaled as the measured force is
        w = piece(arena, A, WRIST)[N_WRIST_PARAMS:]
        if w[3] > 0.0:
            for a in range(d):
                vec[a] = w[4 + a] * bus[L[S.F_MEAS]] / w[3]
        elif math.isfinite(bus[L[S.F_MEAS]]):
            vec[:] = 0.0
    elif s[FROM_SENSOR] != 0.0:
        if active and contact[1] > 0.0:
            c = mj[A[MJ_SENSOR] : A[MJ_SENSOR] + SENSOR_WIDTH]
            nx, ny, nz, tx, ty, tz = c[5], c[6], c[7], c[8], c[9], c[10]
            bx, by, bz = ny * tz - nz * ty, nz * tx - nx * tz, nx * ty - ny * tx
            f = (c[1] * nx + c[2] * tx + c[3] * bx, c[1] * ny + c[2] * ty + c[3] * by,
                 c[1] * nz + c[2] * tz + c[3] * bz)  # fmt: skip
            scale = bus[L[S.F_MEAS]] / c[1]
            for a in range(d):
                vec[a] = f[a] * scale
        elif math.isfinite(bus[L[S.F_MEAS]]):
            vec[:] = 0.0


@inlined  # into ``advance``
def sense_c(forward: int, m: int, d: int, arena: np.ndarray, A: np.ndarray, L: np.ndarray, mj: np.ndarray,
            noise: np.ndarray, k: int, i: int, extras: np.ndarray | None) -> None:  # fmt: skip
    """The joint friction law's force for the physics step to come (``friction``), MuJoCo's
    ``mj_forward`` through its C API (``mjforce.compiled.mujoco_c``), then ``sense``: the sensors
    stage in one compiled call, where the contact is MuJoCo's sensor's."""
    friction(arena, A, L, mj, extras)
    call2(forward, m, d)
    sense(arena, A, L, mj, noise, k, i, extras)


@jit
def friction(arena: np.ndarray, A: np.ndarray, L: np.ndarray, mj: np.ndarray, extras: np.ndarray | None) -> None:
    """What the truth does before every physics step: a whole task's impact peak
    (``mjforce.engine.phases.impact``), the joint friction law
    (``mjforce.world.joint_friction.step``) into MuJoCo's qfrc_applied, from its joint velocities
    now (nothing for Coulomb's law, MuJoCo's own frictionloss), and a freeform surface's proxy
    placed under the tip (``mjforce.world.height.place_proxy``)."""
    hooks = int(piece(arena, A, SETTINGS)[HOOKS])
    if hooks == 0:
        return
    if extras is not None:
        task_hooks(arena, A, L, mj, hooks)
    if not hooks & HOOK_FRICTION:
        return
    params = piece(arena, A, JOINT_FRICTION)
    n = L[S.N_JOINTS]
    joint_friction.step(params, piece(arena, A, JOINT_FRICTION_STATE), mj[A[MJ_QVEL] : A[MJ_QVEL] + n],
                        mj[A[MJ_QFRC] : A[MJ_QFRC] + n])  # fmt: skip


@jit
def task_hooks(arena: np.ndarray, A: np.ndarray, L: np.ndarray, mj: np.ndarray, hooks: int) -> None:
    """``friction``'s part for a whole task and a freeform surface: the impact peak, the proxy."""
    if hooks & HOOK_IMPACT and A[MJ_SENSOR] >= 0:  # a whole task's impact, at every physics step
        found = mj[A[MJ_SENSOR]] > 0.0
        phases.impact(piece(arena, A, TASK), piece(arena, A, TASK_STATE), piece(arena, A, BUS)[L[S.T]],
                      mj[A[MJ_SENSOR] + 1] if found else 0.0)  # fmt: skip
    if hooks & HOOK_PROXY:
        proxy = piece(arena, A, PROXY)
        place_proxy(piece(arena, A, SURFACE), proxy[1], proxy[2], mj[A[MJ_TIP] : A[MJ_TIP] + 3],
                    mj[A[MJ_MOCAP_POS] : A[MJ_MOCAP_POS] + 3], mj[A[MJ_MOCAP_QUAT] : A[MJ_MOCAP_QUAT] + 4])  # fmt: skip


@inlined  # into ``advance``
def physics_c(step2: int, step: int, m: int, d: int, more: int, lag: bool, arena: np.ndarray, A: np.ndarray,
              L: np.ndarray, mj: np.ndarray, extras: np.ndarray | None) -> None:  # fmt: skip
    """The physics stage through MuJoCo's C API: ``mj_step2`` (``mj_forward`` in the sensors stage
    did the step's first half), then ``more`` whole steps, a lagging motor's torque changed
    (``mjforce.instruments.actuators.apply``) and the joint friction law's force (``friction``)
    before each."""
    call2(step2, m, d)
    if more == 0:
        return
    bus, actuators, actuator_state = piece(arena, A, BUS), piece(arena, A, ACTUATORS), piece(arena, A, ACTUATOR_STATE)
    ctrl = mj[A[MJ_CTRL] : A[MJ_CTRL] + L[S.N_JOINTS]]
    for _ in range(more):
        if lag:
            apply(bus, L, actuators, actuator_state, ctrl, False)
        friction(arena, A, L, mj, extras)
        call2(step, m, d)


@jit
def terms(
    bus: np.ndarray, L: np.ndarray, H: np.ndarray, J: np.ndarray, tip: np.ndarray, g: np.ndarray, bias: np.ndarray,
    kin: np.ndarray | None,
) -> None:  # fmt: skip
    """Pinocchio's terms into the step vector (those given: None, or an empty array, is a term
    not asked for or not there yet): H with its lower triangle from the upper (as
    Dynamics.mass_matrix), the tip Jacobian's d task rows, the tip's d coordinates, g,
    C(q, v) v + g(q) at the estimator's (Q_MODEL, V_MODEL), and the kinematics a task-space law
    reads (KIN: ``mjforce.world.tip_terms``). (None is pruned when compiled.)"""
    n, d = L[S.N_JOINTS], L[S.DIM]
    if kin is not None:
        if kin.size:
            bus[L[S.KIN] : L[S.KIN] + kin.size] = kin
    if H is not None:
        if H.size:
            out = matrix(part(bus, L, S.H, n * n), n, n)
            for i in range(n):
                for j in range(n):
                    out[i, j] = H[i, j] if j >= i else H[j, i]
    if J is not None:
        if J.size:
            out = matrix(part(bus, L, S.J, d * n), d, n)
            for a in range(d):
                for j in range(n):
                    out[a, j] = J[a, j]
    if tip is not None:
        if tip.size:
            part(bus, L, S.TIP, d)[:] = tip[:d]
    if g is not None:
        if g.size:
            part(bus, L, S.G, n)[:] = g
    if bias is not None:
        if bias.size:
            part(bus, L, S.BIAS, n)[:] = bias


@jit
def terms_in(
    arena: np.ndarray,
    A: np.ndarray,
    L: np.ndarray,
    H: np.ndarray,
    J: np.ndarray,
    tip: np.ndarray,
    g: np.ndarray,
    bias: np.ndarray,
    kin: np.ndarray | None,
) -> None:
    terms(piece(arena, A, BUS), L, H, J, tip, g, bias, kin)


@jit
def sources(arena: np.ndarray, A: np.ndarray, L: np.ndarray, refs: np.ndarray, i: int,
            extras: np.ndarray | None) -> None:  # fmt: skip
    """The task's references (row i of the block: qd, qd_dot, qd_ddot, xd, lambda_d), and the
    force and normal the controller uses, from the source the scenario names: force 0 sensor,
    1 estimator, 2 none, 3 observer; normal 0 surface (at the model's tip), 1 estimator, 2 none,
    3 observer, 4-6 a normal estimator (``mjforce.engine.normals``) (``mjforce.engine.config``'s
    FORCE_SOURCES and NORMAL_SOURCES). An estimated force is its norm (eq. 19), or with PROJECT
    its vector's part along the normal used. Then a whole task's phase (``mjforce.engine.phases``),
    which may change the references and the normal."""
    bus, s = piece(arena, A, BUS), piece(arena, A, SETTINGS)
    d = L[S.DIM]
    a = L[S.QD]
    for c in range(refs.shape[1]):
        bus[a + c] = refs[i, c]
    fm, nm = s[FORCE_MODE], s[NORMAL_MODE]
    out = part(bus, L, S.NORMAL_USED, d)
    phased = s[WHOLE_TASK] != 0.0
    if nm == 0.0:
        unit_normal(piece(arena, A, ASSUMED), part(bus, L, S.TIP, d), out)
    elif nm == 1.0:
        out[:] = part(bus, L, S.NORMAL_HAT, d)
    elif nm == 3.0:
        out[:] = part(bus, L, S.NORMAL_OBS, d)
    elif nm >= 4.0:  # in contact: always for a task that starts in it, else phase 1
        if extras is not None:
            update = not phased or piece(arena, A, TASK_STATE)[phases.PHASE] == 1.0
            normals.estimate(bus, L, piece(arena, A, NORMAL_EST), piece(arena, A, NORMAL_EST_STATE), update, out)
    else:
        out[:] = np.nan
    source = S.F_MEAS if fm == 0.0 else S.F_HAT if fm == 1.0 else S.F_OBS if fm == 3.0 else -1
    if s[PROJECT] != 0.0:  # the estimator's or the observer's force vector along the normal used
        vector = part(bus, L, S.F_HAT_VEC if fm == 1.0 else S.F_OBS_VEC, d)
        along = 0.0
        for c in range(d):
            along += out[c] * vector[c]
        bus[L[S.F_USED]] = along
    else:
        bus[L[S.F_USED]] = bus[L[source]] if source >= 0 else np.nan
    part(bus, L, S.X_TARGET, d)[:] = part(bus, L, S.XD, d)
    if extras is not None:
        if phased:
            phases.step(bus, L, piece(arena, A, TASK), piece(arena, A, TASK_STATE), piece(arena, A, ASSUMED),
                        piece(arena, A, SURFACE), refs[i, refs.shape[1] - 1])  # fmt: skip


#: what post returns: nothing to say, a state or estimate not finite, a joint too fast, the
#: contact lost for the limit's length (the first time), MuJoCo's clock set back (it resets the
#: data on a bad state)
OK, NOT_FINITE, TOO_FAST, CONTACT_LOST, RESET = 0, 1, 2, 3, 4


@jit
def post(
    bus: np.ndarray,
    L: np.ndarray,
    acc: np.ndarray,
    t_eval_s: float,
    vmax: float,
    loss: np.ndarray,
    ctrl: np.ndarray,
    ideal_actuators: bool,
    rec: np.ndarray,
    rows: np.ndarray,
    mujoco_time: float,
    physics_dt: float,
    t_end_s: float,
) -> int:
    """After the controller: the divergence checks, the time out of contact, the torque to
    MuJoCo (with ideal actuators) and as the estimator's "last torque", the metrics' sums.
    loss = [seconds out of contact, limit s, contact task, dt s, already said, from s, to s]
    (a whole task: its slide)."""
    n = L[S.N_JOINTS]
    q, qdot, tau, qhat = (
        part(bus, L, S.Q, n),
        part(bus, L, S.QDOT, n),
        part(bus, L, S.TAU, n),
        part(bus, L, S.QDOT_HAT, n),
    )
    code = OK
    for j in range(n):
        if not (math.isfinite(q[j]) and math.isfinite(qdot[j]) and math.isfinite(tau[j]) and math.isfinite(qhat[j])):
            code = NOT_FINITE
        elif abs(qdot[j]) > vmax and code == OK:
            code = TOO_FAST
    if code == OK and abs(mujoco_time - bus[L[S.T]]) > 0.5 * physics_dt:
        code = RESET
    t = bus[L[S.T]]
    if loss[2] != 0.0 and max(CONTACT_GRACE_S, loss[5]) <= t < loss[6] and bus[L[S.IN_CONTACT]] == 0.0:
        loss[0] += loss[3]  # counted like the metric contact_lost_s
        if loss[0] >= loss[1] - 1e-12 and loss[4] == 0.0 and code == OK:
            loss[4] = 1.0
            code = CONTACT_LOST
    prev, applied = part(bus, L, S.TAU_PREV, n), part(bus, L, S.TAU_APPLIED, n)
    if ideal_actuators:  # else the motor models applied it, and told the estimators (``command``)
        for j in range(n):
            prev[j] = tau[j]  # what the estimator will know was commanded
            ctrl[j] = tau[j]
            applied[j] = tau[j]
    accumulate(bus, L, acc, t_eval_s, t_end_s)
    # one step in rows[1] into the record (rows[0]: rows so far; rows[2]: the step's index);
    # the step that ends a run is recorded by the loop, which knows it ends
    if int(rows[2]) % int(rows[1]) == 0:
        rec[int(rows[0]), :] = bus[: L[S.RECORDED]]
        rows[0] += 1
    rows[2] += 1
    return code


@jit
def record(arena: np.ndarray, A: np.ndarray, L: np.ndarray, mj: np.ndarray, rec: np.ndarray, mujoco_time: float) -> int:
    """After the controller: the torque through the motor models (unless ideal), then ``post``."""
    bus, s = piece(arena, A, BUS), piece(arena, A, SETTINGS)
    n = L[S.N_JOINTS]
    ctrl = mj[A[MJ_CTRL] : A[MJ_CTRL] + n]
    ideal = s[IDEAL] != 0.0
    if not ideal:
        act, act_state = piece(arena, A, ACTUATORS), piece(arena, A, ACTUATOR_STATE)
        command(bus, L, act, act_state)
        apply(bus, L, act, act_state, ctrl, True)
    return post(bus, L, piece(arena, A, ACC), s[T_EVAL], s[VMAX], piece(arena, A, LOSS), ctrl, ideal, rec,
                 piece(arena, A, COUNTS), mujoco_time, s[PHYSICS_DT], s[T_END])  # fmt: skip


@inlined  # into ``advance``
def fused(
    est_kind: int,
    ctrl_kind: int,
    obs_kind: int,
    arena: np.ndarray,
    A: np.ndarray,
    L: np.ndarray,
    L_obs: np.ndarray,
    mj: np.ndarray,
    refs: np.ndarray,
    rec: np.ndarray,
    extras: np.ndarray | None,
    H: np.ndarray,
    J: np.ndarray,
    tip: np.ndarray,
    g: np.ndarray,
    bias: np.ndarray,
    kin: np.ndarray,
    i: int,
    mujoco_time: float,
) -> int:
    """The fused stages of the built-in plugins (their numbers in ``dispatch.KERNELS``, compiled
    in as constants: ``fused_step``; the observer's NOT_LISTED without one), in the loop's order:
    the model terms into the step vector, the estimator, the observer (with its offsets,
    ``signals.observer_offsets``), the sources, the controller, the record; returns post's code."""
    bus = piece(arena, A, BUS)
    terms(bus, L, H, J, tip, g, bias, kin)
    dispatch.run(est_kind, bus, L, piece(arena, A, EST_PARAMS), piece(arena, A, EST_STATE))
    dispatch.run(obs_kind, bus, L_obs, piece(arena, A, OBS_PARAMS), piece(arena, A, OBS_STATE))
    sources(arena, A, L, refs, i, extras)
    dispatch.run(ctrl_kind, bus, L, piece(arena, A, CTRL_PARAMS), piece(arena, A, CTRL_STATE))
    return record(arena, A, L, mj, rec, mujoco_time)


#: what ``advance`` runs: the fused step; the whole step; the physics; the sensors
FUSED_ONLY, WHOLE, PHYSICS, SENSE = range(4)


@jit
def advance(
    est_kind: int,
    ctrl_kind: int,
    obs_kind: int,
    T: np.ndarray,
    extras: np.ndarray | None,
    H: np.ndarray | None,
    J: np.ndarray | None,
    g: np.ndarray | None,
    bias: np.ndarray | None,
    k: int,
    i: int,
    mujoco_time: float,
    mode: int,
) -> int:
    """Control step k, or a part of it, in one compiled call, by ``mode``: FUSED_ONLY, ``fused``
    (the model terms to the record); WHOLE, that and, if the checks found nothing, the physics to
    t_(k+1) and the sensors of step k + 1 (row i + 1 of the blocks) through MuJoCo's C API;
    PHYSICS, the physics alone (after a step Python looked at); SENSE, the sensors of step k
    (row i) alone. One compiled function for all four, so a run on the C path compiles one.
    The run's long-lived arrays come as one table of addresses (``mjforce.compiled.arena.table``:
    a call costs 0.06-0.09 us for each array handed over), the tip's position and a task-space
    law's kinematics too; Pinocchio's other terms as arrays (None: not asked for). Returns
    post's code (OK but for the fused step)."""
    arena, A, L, L_obs = ar.f64(T, ar.T_ARENA), ar.i64(T, ar.T_WHERE), ar.i64(T, ar.T_L), ar.i64(T, ar.T_L_OBS)
    mj, refs, noise, rec = ar.f64(T, ar.T_MJ), ar.f64_2d(T, ar.T_REFS), ar.f64_2d(T, ar.T_NOISE), ar.f64_2d(T, ar.T_REC)
    if mode != SENSE:
        if mode != PHYSICS:
            code = fused(est_kind, ctrl_kind, obs_kind, arena, A, L, L_obs, mj, refs, rec, extras, H, J,
                         ar.f64(T, ar.T_TIP), g, bias, ar.f64(T, ar.T_KIN), i, mujoco_time)  # fmt: skip
            if mode == FUSED_ONLY or code != OK:
                return code
        physics_c(A[C_STEP2], A[C_STEP], A[C_MODEL], A[C_DATA], A[C_MORE], A[C_LAG] != 0, arena, A, L, mj, extras)
        if mode == PHYSICS:
            return OK
        k, i = k + 1, i + 1  # the whole step: the next step's sensors
    sense_c(A[C_FORWARD], A[C_MODEL], A[C_DATA], arena, A, L, mj, noise, k, i, extras)  # one call site: compiled once
    return OK


def types_of(*args: object) -> tuple:
    """numba's types of the arguments."""
    return tuple(numba.typeof(a) for a in args)


def entry_point(f: numba.core.registry.CPUDispatcher, types: tuple) -> Callable[..., object]:
    """f compiled for exactly these argument types (or loaded from numba's cache), as the compiled
    function itself: called with arguments of those types, it skips numba's dispatch (~0.2 us a
    call), and checks nothing, so the caller keeps the types (``Stages.step`` checks them twice)."""
    f.compile(types)
    return f.overloads[types].entry_point


def fused_step(est_kind: int, ctrl_kind: int, obs_kind: int, args: tuple) -> Callable[..., int]:
    """``advance`` for these kernels (compile-time constants) and these arguments: called with
    (est_kind, ctrl_kind, obs_kind, *args). One compiled function per combination of kernels
    serves the fused step, the whole one and their parts (its ``mode``), so a run compiles it once."""
    literals = tuple(numba.types.literal(k) for k in (est_kind, ctrl_kind, obs_kind))
    return entry_point(advance, (*literals, *types_of(*args)))


def run_arena(
    layout_new: np.ndarray,
    cfg: SimConfig,
    n: int,
    surface: Surface | None,
    assumed: Surface | None,
    contact_task: bool,
    from_sensor: bool,
    estimator: Kernel | None,
    controller: Kernel | None,
    observer: Kernel | None = None,
) -> Arena:
    """The run's own arrays as the arena's parts, in the order of the part indices above: the
    step vector, the surfaces' kernel parameters (-1: none), the instruments' parameters and
    states, the metrics' sums, the contact-loss clock, the record's counters, the contact
    read from the contact list, the settings, the kernels' parameters and states (empty on
    the Python path), the assumed surface, the observer's parameters and state (empty
    without one), and the joint friction law's parameters and state."""
    settings = np.zeros(14)
    # where the encoders read in MuJoCo's qpos: the links (0), or an elastic joint's motors (n on)
    settings[ENCODER] = float(n) if cfg.elastic is not None and cfg.elastic.motor_encoders else 0.0
    hooks = (HOOK_FRICTION * cfg.joint_friction.applied + HOOK_PROXY * bool(cfg.proxy)
             + HOOK_IMPACT * bool(cfg.phases))  # fmt: skip
    settings[[WHOLE_TASK, HOOKS, FORCE_VECTOR]] = (float(bool(cfg.phases)), float(hooks),
                                                  float(cfg.normal_source in ("force", "fused")))  # fmt: skip
    settings[[DT, T_EVAL, VMAX, IDEAL, PHYSICS_DT, FROM_SENSOR, FORCE_MODE, NORMAL_MODE, PROJECT, T_END]] = (
        cfg.control_dt_s, cfg.t_eval_s, cfg.max_joint_velocity_rad_s, float(cfg.actuators.ideal), cfg.physics_dt_s,
        float(from_sensor), FORCE_SOURCES.index(cfg.force_source), NORMAL_SOURCES.index(cfg.normal_source),
        float(cfg.force_projection == "normal"), cfg.t_end_s,
    )  # fmt: skip
    none = np.zeros(0)
    return pack(
        [
            layout_new,
            surface.kernel_params() if surface is not None else np.array([-1.0]),
            cfg.sensors.params(n, cfg.control_dt_s),
            cfg.sensors.state(n),
            cfg.actuators.params(n, cfg.physics_dt_s),
            cfg.actuators.state(n),
            accumulator(n, np.asarray(cfg.force_dynamics) if cfg.force_dynamics else None),
            [
                0.0,
                cfg.contact_loss_limit_s,
                float(contact_task),
                cfg.control_dt_s,
                0.0,
                cfg.t_eval_s if cfg.t_end_s != math.inf else 0.0,
                cfg.t_end_s,
            ],
            [0.0, cfg.record_every, 0.0],  # rows recorded, record_every, steps
            np.zeros(5),
            settings,
            estimator.params if estimator is not None else none,
            estimator.state if estimator is not None else none,
            controller.params if controller is not None else none,
            controller.state if controller is not None else none,
            assumed.kernel_params() if assumed is not None else np.array([-1.0]),
            observer.params if observer is not None else none,
            observer.state if observer is not None else none,
            cfg.joint_friction.params(cfg.physics_dt_s),
            cfg.joint_friction.state(),
            np.asarray(cfg.proxy, dtype=float) if cfg.proxy else np.zeros(3),  # [0] = 0: no proxy
            np.asarray(cfg.phases, dtype=float),
            phases.state(cfg.phases, n),
            normals.params(
                float(NORMAL_SOURCES.index(cfg.normal_source)),
                cfg.normal_bandwidth_hz,
                cfg.normal_speed_m_s,
                cfg.control_dt_s,
            ),
            np.concatenate([cfg.normal_start, [0.0]]),
            cfg.wrist.params(cfg.control_dt_s) if cfg.wrist is not None else none,
        ]
    )
