"""The stages of one control step, in the order the loop runs them.

Each stage reads the step vector (``mjforce.compiled.signals``) and writes its own
signals into it; data flows one way: sensors, model terms, estimator,
sources, controller, record, verdict, then physics. ``Stages`` holds what one
run needs (MuJoCo's data, the plugins or their kernels, the noise and
references ahead of time, the record) and gives each stage as a method
taking the control step k.

The estimator and controller stages come in two forms, the plugin's
``update()`` (the Python path) or its compiled kernel (the fast path); every
other stage is the same on both paths. The compiled stages take the run's
memory as two vectors (``mjforce.compiled.arena``: the arena of the run's own arrays,
and one view of MuJoCo's), because each array handed to a compiled function
costs about 0.09 us a call. When both plugins are built-ins
(``mjforce.engine.dispatch``), the fast path goes one step further: the estimator,
sources, controller and record stages run as one compiled call (``step``),
the same compiled stages in the same order, so the result is the same to the
bit (tests/test_fast_path.py).

Only this module and ``mjforce.engine.readout`` touch MuJoCo.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import TYPE_CHECKING

import mujoco
import numba
import numpy as np
import pinocchio as pin

from mjforce.compiled import signals as S
from mjforce.compiled.arena import mujoco_view, pack, piece
from mjforce.compiled.kernel import Kernel, jit, part
from mjforce.engine import dispatch
from mjforce.engine.metrics import CONTACT_GRACE_S, accumulate, accumulator
from mjforce.engine.readout import contact_force, only_pair_collides, sensor_reads_pair
from mjforce.instruments.sensors import apply, command, measure
from mjforce.plugins.controller import ControlInput, Reference
from mjforce.plugins.estimator import GroundTruth, Measurement
from mjforce.world.surface import unit_normal

if TYPE_CHECKING:
    from mjforce.engine.simulation import Simulation

BLOCK = 10_000  #: control steps of references and noise computed at a time
FORCE_SOURCES = ("sensor", "estimator", "none")
NORMAL_SOURCES = ("surface", "estimator", "none")
_WORLD = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED

_BAD_STATE_NAMES = (
    mujoco.mjtWarning.mjWARN_BADCTRL,  # a torque MuJoCo refused (and replaced by zero)
    mujoco.mjtWarning.mjWARN_BADQACC,
    mujoco.mjtWarning.mjWARN_BADQVEL,
    mujoco.mjtWarning.mjWARN_BADQPOS,
)
_BAD_STATE = np.array([int(w) for w in _BAD_STATE_NAMES])

# the arena's parts (``mjforce.compiled.arena``), in this order
# (SURFACE is MuJoCo's, for the truth; ASSUMED the one the known-surface normal assumes)
(BUS, SURFACE, SENSORS, SENSOR_STATE, ACTUATORS, ACTUATOR_STATE, ACC, LOSS, COUNTS, CONTACT, SETTINGS,
 EST_PARAMS, EST_STATE, CTRL_PARAMS, CTRL_STATE, ASSUMED) = range(16)  # fmt: skip
N_PARTS = 16
#: the name of the fused stage, in a profile
FUSED = "estimator..record (one call)"
#: after the parts' bounds, the table ``A`` holds where MuJoCo's arrays start in its view
MJ_QPOS, MJ_QVEL, MJ_TIP, MJ_ANCHORS, MJ_CTRL, MJ_SENSOR = range(N_PARTS + 1, N_PARTS + 7)
#: the SETTINGS part: the run's numbers the compiled stages read (flags and modes as floats)
DT, T_EVAL, VMAX, IDEAL, PHYSICS_DT, FROM_SENSOR, FORCE_MODE, NORMAL_MODE = range(8)


@jit
def _sense(arena: np.ndarray, A: np.ndarray, L: np.ndarray, mj: np.ndarray, noise: np.ndarray, k: int, i: int) -> None:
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
    measure(bus, L, piece(arena, A, SENSORS), piece(arena, A, SENSOR_STATE), noise, i)


@jit
def _terms(
    bus: np.ndarray, L: np.ndarray, H: np.ndarray, J: np.ndarray, tip: np.ndarray, g: np.ndarray, bias: np.ndarray
) -> None:
    """Pinocchio's terms into the step vector (those given: an empty array is a term not asked
    for): H with its lower triangle from the upper (as Dynamics.mass_matrix), the tip
    Jacobian's d task rows, the tip's d coordinates, g, and C(q, v) v + g(q) at the estimator's
    (Q_MODEL, V_MODEL)."""
    n, d = L[S.N_JOINTS], L[S.DIM]
    if H.size:
        out = part(bus, L, S.H, n * n).reshape(n, n)
        for i in range(n):
            for j in range(n):
                out[i, j] = H[i, j] if j >= i else H[j, i]
    if J.size:
        out = part(bus, L, S.J, d * n).reshape(d, n)
        for a in range(d):
            for j in range(n):
                out[a, j] = J[a, j]
    if tip.size:
        part(bus, L, S.TIP, d)[:] = tip[:d]
    if g.size:
        part(bus, L, S.G, n)[:] = g
    if bias.size:
        part(bus, L, S.BIAS, n)[:] = bias


@jit
def _terms_in(
    arena: np.ndarray,
    A: np.ndarray,
    L: np.ndarray,
    H: np.ndarray,
    J: np.ndarray,
    tip: np.ndarray,
    g: np.ndarray,
    bias: np.ndarray,
) -> None:
    _terms(piece(arena, A, BUS), L, H, J, tip, g, bias)


@jit
def _sources(arena: np.ndarray, A: np.ndarray, L: np.ndarray, refs: np.ndarray, i: int) -> None:
    """The task's references (row i of the block: qd, qd_dot, qd_ddot, xd, lambda_d), and the
    force and normal the controller uses, from the source the scenario names: force 0 sensor,
    1 estimator, 2 none; normal 0 surface (at the model's tip), 1 estimator, 2 none."""
    bus, s = piece(arena, A, BUS), piece(arena, A, SETTINGS)
    d = L[S.DIM]
    a = L[S.QD]
    for c in range(refs.shape[1]):
        bus[a + c] = refs[i, c]
    fm = s[FORCE_MODE]
    bus[L[S.F_USED]] = bus[L[S.F_MEAS]] if fm == 0.0 else bus[L[S.F_HAT]] if fm == 1.0 else np.nan
    out = part(bus, L, S.NORMAL_USED, d)
    if s[NORMAL_MODE] == 0.0:
        unit_normal(piece(arena, A, ASSUMED), part(bus, L, S.TIP, d), out)
    elif s[NORMAL_MODE] == 1.0:
        out[:] = part(bus, L, S.NORMAL_HAT, d)
    else:
        out[:] = np.nan


#: what _post returns: nothing to say, a state or estimate not finite, a joint too fast, the
#: contact lost for the limit's length (the first time), MuJoCo's clock set back (it resets the
#: data on a bad state)
OK, NOT_FINITE, TOO_FAST, CONTACT_LOST, RESET = 0, 1, 2, 3, 4


@jit
def _post(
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
) -> int:
    """After the controller: the divergence checks, the time out of contact, the torque to
    MuJoCo (with ideal actuators) and as the estimator's "last torque", the metrics' sums.
    loss = [seconds out of contact, limit s, contact task, dt s, already said]."""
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
    if loss[2] != 0.0 and bus[L[S.T]] >= CONTACT_GRACE_S and bus[L[S.IN_CONTACT]] == 0.0:
        loss[0] += loss[3]  # counted like the metric contact_lost_s
        if loss[0] >= loss[1] - 1e-12 and loss[4] == 0.0 and code == OK:
            loss[4] = 1.0
            code = CONTACT_LOST
    prev, applied = part(bus, L, S.TAU_PREV, n), part(bus, L, S.TAU_APPLIED, n)
    for j in range(n):
        prev[j] = tau[j]  # what the estimator will know was commanded
        if ideal_actuators:  # else the physics stage applies it through the actuator models
            ctrl[j] = tau[j]
            applied[j] = tau[j]
    accumulate(bus, L, acc, t_eval_s)
    # one step in rows[1] into the record (rows[0]: rows so far; rows[2]: the step's index);
    # the step that ends a run is recorded by the loop, which knows it ends
    if int(rows[2]) % int(rows[1]) == 0:
        rec[int(rows[0]), :] = bus[: L[S.RECORDED]]
        rows[0] += 1
    rows[2] += 1
    return code


@jit
def _record(
    arena: np.ndarray, A: np.ndarray, L: np.ndarray, mj: np.ndarray, rec: np.ndarray, mujoco_time: float
) -> int:
    """After the controller: the torque through the motor models (unless ideal), then ``_post``."""
    bus, s = piece(arena, A, BUS), piece(arena, A, SETTINGS)
    n = L[S.N_JOINTS]
    ctrl = mj[A[MJ_CTRL] : A[MJ_CTRL] + n]
    ideal = s[IDEAL] != 0.0
    if not ideal:
        act, act_state = piece(arena, A, ACTUATORS), piece(arena, A, ACTUATOR_STATE)
        command(bus, L, act, act_state)
        apply(bus, L, act, act_state, ctrl, True)
    return _post(bus, L, piece(arena, A, ACC), s[T_EVAL], s[VMAX], piece(arena, A, LOSS), ctrl, ideal, rec,
                 piece(arena, A, COUNTS), mujoco_time, s[PHYSICS_DT])  # fmt: skip


@jit
def _step(
    est_kind: int,
    ctrl_kind: int,
    arena: np.ndarray,
    A: np.ndarray,
    L: np.ndarray,
    mj: np.ndarray,
    refs: np.ndarray,
    rec: np.ndarray,
    H: np.ndarray,
    J: np.ndarray,
    tip: np.ndarray,
    g: np.ndarray,
    bias: np.ndarray,
    i: int,
    mujoco_time: float,
) -> int:
    """The fused stages of two built-in plugins (their numbers in ``dispatch.KERNELS``, compiled
    in as constants: ``fused_step``), in the loop's order: the model terms into the step vector,
    the estimator, the sources, the controller, the record; returns _post's code."""
    bus = piece(arena, A, BUS)
    _terms(bus, L, H, J, tip, g, bias)
    dispatch.run(est_kind, bus, L, piece(arena, A, EST_PARAMS), piece(arena, A, EST_STATE))
    _sources(arena, A, L, refs, i)
    dispatch.run(ctrl_kind, bus, L, piece(arena, A, CTRL_PARAMS), piece(arena, A, CTRL_STATE))
    return _record(arena, A, L, mj, rec, mujoco_time)


def types_of(*args: object) -> tuple:
    """numba's types of the arguments."""
    return tuple(numba.typeof(a) for a in args)


def entry_point(f: numba.core.registry.CPUDispatcher, types: tuple) -> Callable[..., object]:
    """f compiled for exactly these argument types (or loaded from numba's cache), as the compiled
    function itself: called with arguments of those types, it skips numba's dispatch (~0.2 us a
    call), and checks nothing, so the caller keeps the types (``Stages.step`` checks them twice)."""
    f.compile(types)
    return f.overloads[types].entry_point


def fused_step(est_kind: int, ctrl_kind: int, args: tuple) -> Callable[..., int]:
    """``_step`` for this pair of kernels (compile-time constants) and these arguments: called
    with (est_kind, ctrl_kind, *args)."""
    literals = (numba.types.literal(est_kind), numba.types.literal(ctrl_kind))
    return entry_point(_step, (*literals, *types_of(*args)))


class Stages:
    """One run's stages over the step vector; ``Simulation.run`` calls them in order."""

    def __init__(self, sim: Simulation, fast: bool, estimator_kernel: Kernel | None, controller_kernel: Kernel | None):
        cfg, robot = sim.config, sim.robot
        self.sim, self.cfg, self.fast = sim, cfg, fast
        self.m, self.d = robot.mj, sim.data
        self.lay = sim.layout
        self.L = self.lay.offsets
        n = robot.n
        self.n, self.dt, self.N = n, cfg.control_dt_s, cfg.steps + 1
        self.rec = np.full((sim.record_rows, self.lay.recorded), np.nan)
        self.status, self.reason, self.last = "ok", "", False
        self.warnings: list[str] = []
        self.modes = np.array([FORCE_SOURCES.index(cfg.force_source), NORMAL_SOURCES.index(cfg.normal_source)])
        # the model terms to compute each step: what the kernels read, and the tip for a known surface
        terms: set[str] = set()
        if fast:
            terms |= estimator_kernel.terms | controller_kernel.terms
        if cfg.normal_source == "surface":
            terms.add("tip")
        self.bias = "bias" in terms
        self.terms = terms
        self.want = tuple(name in terms for name in ("H", "J", "tip", "g"))
        self.none, self.none1 = np.zeros((0, 0)), np.zeros(0)  # a term not asked for
        self.model_out = (self.none, self.none, self.none1, self.none1, self.none1)
        dyn = robot.dynamics
        self.pm, self.pd, self.tip_frame = dyn.model, dyn.data, dyn._tip
        self.tip_placement = dyn.data.oMf[dyn._tip]  # updated in place by Pinocchio
        self.ctrl = self.d.ctrl  # a lagging motor sets it at every physics step (physics)
        self.geoms = (
            robot.surface_geom,
            robot.tip_geom,
            only_pair_collides(self.m, robot.surface_geom, robot.tip_geom),
        )
        # the contact as MuJoCo's sensor writes it (read in the compiled stage, no Python per
        # step), or, where that sensor would miss contacts, filled from the contact list
        self.from_sensor = sensor_reads_pair(self.m, robot.contact_sensor, robot.surface_geom, robot.tip_geom)
        mj_arrays = [self.d.qpos, self.d.qvel, self.d.site_xpos[robot.tip_site], self.d.xanchor[:n], self.d.ctrl]
        if self.from_sensor:
            mj_arrays.append(self.d.sensordata[robot.contact_sensor : robot.contact_sensor + 5])
        self.mj, mj_at = mujoco_view(self.d, mj_arrays)
        # noise: one seeded stream per signal, drawn a block at a time
        self.rng_q = np.random.default_rng([cfg.seed, 1])
        self.rng_f = np.random.default_rng([cfg.seed, 2])
        self.gaussian = cfg.sensors.noise == "gaussian"
        self.ideal_actuators = cfg.actuators.ideal
        self.lag = cfg.actuators.bandwidth_hz > 0
        self.block_from = -BLOCK
        # the run's own arrays as parts of one vector (mjforce.compiled.arena); the names below are views
        est_kind = dispatch.number(estimator_kernel.step) if fast else dispatch.NOT_LISTED
        ctrl_kind = dispatch.number(controller_kernel.step) if fast else dispatch.NOT_LISTED
        settings = np.zeros(8)
        settings[[DT, T_EVAL, VMAX, IDEAL, PHYSICS_DT, FROM_SENSOR, FORCE_MODE, NORMAL_MODE]] = (
            self.dt, cfg.t_eval_s, cfg.max_joint_velocity_rad_s, float(self.ideal_actuators), cfg.physics_dt_s,
            float(self.from_sensor), *self.modes,
        )  # fmt: skip
        none = self.none1  # a plugin without a kernel: no parameters or state in the arena
        arena = pack(
            [
                self.lay.new(),
                sim.surface.kernel_params() if sim.surface is not None else np.array([-1.0]),
                cfg.sensors.params(n, self.dt),
                cfg.sensors.state(n),
                cfg.actuators.params(n, cfg.physics_dt_s),
                cfg.actuators.state(n),
                accumulator(n),
                [0.0, cfg.contact_loss_limit_s, float(sim.task.in_contact), cfg.control_dt_s, 0.0],
                [0.0, cfg.record_every, 0.0],  # rows recorded, record_every, steps
                np.zeros(5),
                settings,
                estimator_kernel.params if fast else none,
                estimator_kernel.state if fast else none,
                controller_kernel.params if fast else none,
                controller_kernel.state if fast else none,
                sim.assumed_surface.kernel_params() if sim.assumed_surface is not None else np.array([-1.0]),
            ]
        )
        self.arena = arena.data
        self.A = np.concatenate([arena.where, mj_at])
        (self.bus, self.surface, self.sensors, self.sensor_state, self.actuators, self.actuator_state, self.acc,
         self.loss, self.counts, self.contact) = (arena.view(i) for i in range(SETTINGS))  # fmt: skip
        # slices of the step vector the Python code reads and writes
        o, sz = self.L, self.lay.sizes
        self.sl = {sig: slice(int(o[sig]), int(o[sig]) + sz[sig]) for sig in sz}
        self.bus[self.sl[S.TAU_PREV]] = 0.0  # nothing was applied before t = 0
        # views of the step vector that Pinocchio reads (the vector is never reallocated)
        self.v_qmeas, self.v_qmodel, self.v_vmodel = (self.bus[self.sl[s]] for s in (S.Q_MEAS, S.Q_MODEL, S.V_MODEL))
        self.uses_truth = type(sim.estimator).uses_truth
        # the arguments of the per-step calls that stay the same all run, bound once
        self.contact_args = (self.m, self.d, *self.geoms)
        self.head = (self.arena, self.A, self.L)
        self.mjd, self.more = (self.m, self.d), cfg.substeps - 1
        self.fused = fast and est_kind != dispatch.NOT_LISTED and ctrl_kind != dispatch.NOT_LISTED
        self.kinds = (est_kind, ctrl_kind)
        if fast:
            self.est_step, self.est_args = estimator_kernel.step, (self.bus, self.L, arena.view(EST_PARAMS),
                                                                   arena.view(EST_STATE))  # fmt: skip
            self.ctrl_step, self.ctrl_args = controller_kernel.step, (self.bus, self.L, arena.view(CTRL_PARAMS),
                                                                      arena.view(CTRL_STATE))  # fmt: skip

    def compile(self) -> float:
        """Compile (or load from numba's cache) every compiled stage this run will call, for its
        arguments' types, so that the run's clock times the run alone; returns the seconds."""
        t0 = time.perf_counter()
        self._next_block(0)  # what sense(0) would do first: the same draws
        n, want = self.n, self.want
        self.sense_call = entry_point(_sense, types_of(*self.head, self.mj, self.noise_block, 0, 0))
        # Pinocchio's terms as they will come (C-ordered float64), or the empty "not asked for"
        terms = (
            np.zeros((n, n)) if want[0] else self.none,
            np.zeros((6, n)) if want[1] else self.none,
            np.zeros(3) if want[2] else self.none1,
            np.zeros(n) if want[3] else self.none1,
            np.zeros(n) if self.bias else self.none1,
        )
        if self.fused:
            self.fused_call = fused_step(*self.kinds, (*self.head, self.mj, self.ref_block, self.rec, *terms, 0, 0.0))
        else:
            _terms_in.compile(types_of(*self.head, *terms))
            _sources.compile(types_of(*self.head, self.ref_block, 0))
            _record.compile(types_of(*self.head, self.mj, self.rec, 0.0))
            for step, args in ((self.est_step, self.est_args), (self.ctrl_step, self.ctrl_args)) if self.fast else ():
                if hasattr(step, "compile"):  # a numba dispatcher, as the kernel contract asks
                    step.compile(types_of(*args))
        return time.perf_counter() - t0

    def stages(self) -> list[tuple[str, Callable[[int], None]]]:
        """(name, stage) in the order a control step runs them, physics excepted: with two
        built-in kernels, the estimator to the record in one compiled call."""
        if self.fused:
            return [("sensors", self.sense), ("model terms", self.model_terms), (FUSED, self.step),
                    ("verdict", self.verdict)]  # fmt: skip
        return [("sensors", self.sense), ("model terms", self.model_terms), ("estimator", self.estimate),
                ("sources", self.sources), ("controller", self.control), ("record", self.record),
                ("verdict", self.verdict)]  # fmt: skip

    # -- 1. sensors ------------------------------------------------------------------------------
    def sense(self, k: int) -> None:
        """MuJoCo at t_k with the last torque still held; the truth, then the measurements."""
        mujoco.mj_forward(self.m, self.d)
        if k - self.block_from >= BLOCK:
            self._next_block(k)
        if not self.from_sensor:
            active, f, penetration = contact_force(*self.contact_args)
            self.contact[0], self.contact[1], self.contact[4] = float(active), f, -penetration
        self.sense_call(*self.head, self.mj, self.noise_block, k, k - self.block_from)  # _sense

    def _next_block(self, k: int) -> None:
        """References and noise for the next BLOCK steps, vectorised."""
        self.block_from = k
        ks = np.arange(k, min(k + BLOCK, self.N))
        refs = self.sim.task.table(ks * self.dt)
        # C-ordered float64 always: the compiled stages are called with the types of the first block
        self.ref_block = np.ascontiguousarray(np.column_stack([refs.qd, refs.qd_dot, refs.qd_ddot, refs.xd,
                                                               refs.force_N]), dtype=float)  # fmt: skip
        if self.gaussian:
            u_q, u_f = self.rng_q.standard_normal((len(ks), self.n)), self.rng_f.standard_normal(len(ks))
        else:
            u_q, u_f = self.rng_q.uniform(-1.0, 1.0, (len(ks), self.n)), self.rng_f.uniform(-1.0, 1.0, len(ks))
        self.noise_block = np.ascontiguousarray(np.column_stack([u_q, u_f]), dtype=float)

    # -- 2. model terms --------------------------------------------------------------------------
    def model_terms(self, k: int) -> None:
        """H, J, the tip and g at the measured q, and the bias the estimator asked for in its last
        step (Pinocchio), once, for every stage that reads them; into the step vector at once,
        or by the fused step."""
        if not self.terms:
            return
        pm, pd, want, none = self.pm, self.pd, self.want, self.none
        q = self.v_qmeas
        H = pin.crba(pm, pd, q) if want[0] else none
        if want[1]:  # also places the tip frame
            J = pin.computeFrameJacobian(pm, pd, q, self.tip_frame, _WORLD)
        else:
            J = none
            if want[2]:
                pin.framesForwardKinematics(pm, pd, q)
        tip = self.tip_placement.translation if want[2] else self.none1
        g = pin.computeGeneralizedGravity(pm, pd, q) if want[3] else self.none1
        # C(q, v) v + g(q) at the (q, v) the estimator wrote in its last step (none before the first)
        bias = pin.nonLinearEffects(pm, pd, self.v_qmodel, self.v_vmodel) if self.bias and k > 0 else self.none1
        if self.fused:
            self.model_out = (H, J, tip, g, bias)
        else:
            _terms_in(*self.head, H, J, tip, g, bias)

    # -- 3.-6. the estimator to the record, one compiled call ------------------------------------
    def step(self, k: int) -> None:
        args = (*self.head, self.mj, self.ref_block, self.rec, *self.model_out, k - self.block_from, self.d.time)
        if k < 2:  # the arguments' types are settled once the bias is there (k = 1): check them then
            self.fused_call = fused_step(*self.kinds, args)
        self.code = self.fused_call(*self.kinds, *args)

    # -- 3. estimator ----------------------------------------------------------------------------
    def estimate(self, k: int) -> None:
        if self.fast:
            self.est_step(*self.est_args)
            return
        b, sl, L = self.bus, self.sl, self.L
        truth = None
        if self.uses_truth:
            truth = GroundTruth(
                b[sl[S.QDOT]].copy(), float(b[L[S.F]]), b[sl[S.NORMAL]].copy(), bool(b[L[S.IN_CONTACT]])
            )
        f = float(b[L[S.F_MEAS]])
        m = Measurement(
            float(b[L[S.T]]), b[sl[S.Q_MEAS]].copy(), b[sl[S.TAU_PREV]].copy(), None if math.isnan(f) else f, truth
        )
        est = self.sim.estimator.update(m)
        b[sl[S.QDOT_HAT]] = est.qdot
        b[L[S.F_HAT]] = np.nan if est.force_N is None else est.force_N
        b[sl[S.NORMAL_HAT]] = np.nan if est.normal is None else est.normal

    # -- 4. references and sources ---------------------------------------------------------------
    def sources(self, k: int) -> None:
        _sources(*self.head, self.ref_block, k - self.block_from)

    # -- 5. controller ---------------------------------------------------------------------------
    def control(self, k: int) -> None:
        if self.fast:
            self.ctrl_step(*self.ctrl_args)
            return
        b, sl, L = self.bus, self.sl, self.L
        f, normal = float(b[L[S.F_USED]]), b[sl[S.NORMAL_USED]]
        ref = Reference(
            b[sl[S.QD]].copy(), b[sl[S.QD_DOT]].copy(), b[sl[S.QD_DDOT]].copy(), b[sl[S.XD]].copy(), float(b[L[S.F_D]])
        )
        u = ControlInput(
            float(b[L[S.T]]),
            b[sl[S.Q_MEAS]].copy(),
            b[sl[S.QDOT_HAT]].copy(),
            None if self.modes[0] == 2 else f,
            None if self.modes[1] == 2 else normal.copy(),
            ref,
        )
        b[sl[S.TAU]] = self.sim.controller.update(u)

    # -- 6. record -----------------------------------------------------------------------------
    def record(self, k: int) -> None:
        """The torque through the motor models into MuJoCo's ctrl; the checks (divergence, contact
        loss); the step into the metrics' sums (every step) and into the record (one in
        record_every)."""
        self.code = _record(*self.head, self.mj, self.rec, self.d.time)

    # -- 7. verdict ------------------------------------------------------------------------------
    def verdict(self, k: int) -> None:
        """Whether this step ends the run (divergence, Ctrl-C, contact loss): the compiled checks'
        code, in words; the step that ends a run is always recorded."""
        code = self.code
        if code != OK or k % 50 == 0:  # the rare cases, and MuJoCo's warnings now and then
            self._verdict(k, code)
        if self.stop is not None and not self.reason and self.stop():
            self.status, self.reason = "interrupted", "stopped by the user"
        self.last = bool(self.reason) or k == self.N - 1
        if self.last and k % self.cfg.record_every != 0:
            self.rec[int(self.counts[0])] = self.bus[: self.lay.recorded]
            self.counts[0] += 1

    @property
    def rows(self) -> int:
        """Rows recorded so far."""
        return int(self.counts[0])

    def _verdict(self, k: int, code: int) -> None:
        if code == CONTACT_LOST:
            lost = f"out of contact for {self.loss[0]:.3g} s in all by t = {self.bus[self.L[S.T]]:.3f} s"
            if self.cfg.contact_loss_fails:
                self.status, self.reason = "contact_lost", lost
            else:
                self.warnings.append(lost)
        reason = self._divergence(k, code)
        if reason:
            self.status, self.reason = "diverged", reason

    def _divergence(self, k: int, code: int) -> str:
        """Why the run must stop now, or "". The compiled check each step, the detail on failure."""
        b, sl = self.bus, self.sl
        if code == NOT_FINITE:
            for name, sig in (
                ("joint position", S.Q),
                ("joint velocity", S.QDOT),
                ("torque", S.TAU),
                ("velocity estimate", S.QDOT_HAT),
            ):
                if not np.all(np.isfinite(b[sl[sig]])):
                    return f"{name} is not finite"
        vmax = self.cfg.max_joint_velocity_rad_s
        if code == TOO_FAST:
            return f"joint velocity {float(np.max(np.abs(b[sl[S.QDOT]]))):.3g} rad/s exceeds the bound {vmax:g} rad/s"
        # on a bad state MuJoCo warns and resets the data, which sets its clock back to 0
        d = self.d
        if code == RESET or d.warning.number[_BAD_STATE].any():
            w = next((w for w in _BAD_STATE_NAMES if d.warning.number[int(w)] > 0), None)
            what = w.name if w is not None else "a reset of the simulation"
            return f"MuJoCo warning {what} (the physics became unstable)"
        return ""

    # -- 8. physics ------------------------------------------------------------------------------
    def physics(self, k: int) -> None:
        """MuJoCo to t_(k+1) with the new torque held. mj_forward in ``sense`` did this step's
        position and velocity stages, so mj_step2 finishes the first physics step."""
        mujoco.mj_step2(*self.mjd)  # the torque is in MuJoCo's ctrl already (record)
        if not self.lag:  # the torque is held over the whole period
            if self.more:
                mujoco.mj_step(*self.mjd, self.more)
            return
        for _ in range(self.more):  # a lagging motor changes its torque at every physics step
            apply(self.bus, self.L, self.actuators, self.actuator_state, self.ctrl, False)
            mujoco.mj_step(*self.mjd)

    stop = None  # set by the loop: a callable that asks the run to stop
    code = OK  # what the record stage's checks found this step
