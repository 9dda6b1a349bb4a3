"""The stages of one control step, in the order the loop runs them.

Each stage reads the step vector (``mjforce.compiled.signals``) and writes its own
signals into it; data flows one way: sensors, model terms, estimator,
sources, controller, record, verdict, then physics. ``Stages`` holds what one
run needs (MuJoCo's data, the plugins or their kernels, the noise and
references ahead of time, the record) and gives each stage as a method
taking the control step k.

This module orchestrates; what compiles is in ``mjforce.engine.compiled_stages``.
The estimator and controller stages come in two forms, the plugin's
``update()`` (the Python path) or its compiled kernel (the fast path); every
other stage is the same on both paths. When both plugins are built-ins
(``mjforce.engine.dispatch``), the fast path goes one step further: the
estimator, sources, controller and record stages run as one compiled call
(``step``), the same compiled stages in the same order, so the result is the
same to the bit (tests/test_fast_path.py); and, with MuJoCo's C API, a whole step
(``advance``): that call, then the physics and the next step's sensors, Pinocchio's
terms the only Python between steps.

Only this module and ``mjforce.engine.readout`` touch MuJoCo.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import mujoco
import numpy as np
import pinocchio as pin

from mjforce.compiled import arena as at
from mjforce.compiled import mujoco_c
from mjforce.compiled import signals as S
from mjforce.compiled.arena import mujoco_view
from mjforce.compiled.arena import table as arena_table
from mjforce.compiled.kernel import Kernel
from mjforce.compiled.signals import Layout
from mjforce.engine import compiled_stages as cs
from mjforce.engine import dispatch, normals, verdict
from mjforce.engine.config import SimConfig
from mjforce.engine.python_path import PythonPath
from mjforce.engine.readout import contact_force, only_pair_collides, sensor_reads_pair
from mjforce.instruments.actuators import apply
from mjforce.plugins.controller import Controller
from mjforce.plugins.estimator import Estimator
from mjforce.world import tip_terms
from mjforce.world.model import Robot
from mjforce.world.surface import Surface
from mjforce.world.task import Task

BLOCK = 10_000  #: control steps of references and noise computed at a time
#: Python looks at every this many control steps: MuJoCo's warnings, a stop asked (Ctrl-C, a
#: signal, the API's ``stop()``), the progress; whole steps (``Stages.advance``) run between
LOOK_EVERY = 50
#: the name of the fused stage, in a profile
FUSED = "estimator..record (one call)"
#: the name of the whole step, in a profile: the estimator to the record, the physics and the
#: next step's sensors (``Stages.advance``)
WHOLE = "estimator..next sensors (one call)"
_WORLD = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


class Stages:
    """One run's stages over the step vector; ``Simulation.run`` calls them in order.

    Its inputs are the run's parts: the robot and MuJoCo's data, the step vector's layout,
    the settings, the task, the true surface (MuJoCo's, for the truth) and the assumed one
    (the known-surface normal), the plugins, their kernels (estimator, controller, observer;
    None: the Python path) and the observer (None: none)."""

    def __init__(
        self,
        robot: Robot,
        data: mujoco.MjData,
        layout: Layout,
        config: SimConfig,
        task: Task,
        surface: Surface | None,
        assumed_surface: Surface | None,
        estimator: Estimator,
        controller: Controller,
        kernels: tuple[Kernel, Kernel, Kernel | None] | None,
        observer: Estimator | None = None,
    ):
        cfg = config
        self.cfg, self.fast = cfg, kernels is not None
        self.task = task
        self.m, self.d = robot.mj, data
        self.lay = layout
        self.L = layout.offsets
        n = robot.n
        self.n, self.dt, self.N = n, cfg.control_dt_s, cfg.steps + 1
        self.rec = np.full((cfg.record_rows, layout.recorded), np.nan)
        self.status, self.reason, self.last = "ok", "", False
        self.warnings: list[str] = []
        self._model_terms(robot, cfg, kernels)
        self._memory(robot, data, layout, cfg, task, surface, assumed_surface, kernels)
        self._terms_at = self._terms_function()
        # noise: one seeded stream per signal, drawn a block at a time
        self.rng_q = np.random.default_rng([cfg.seed, 1])
        self.rng_f = np.random.default_rng([cfg.seed, 2])
        self.rng_w = np.random.default_rng([cfg.seed, 3]) if cfg.wrist is not None else None  # its bias's walk
        self.gaussian = cfg.sensors.noise == "gaussian"
        self.lag = cfg.actuators.bandwidth_hz > 0
        # before each physics step: a joint friction law's force applied, a freeform surface's proxy
        # placed, a whole task's impact peak taken (``compiled_stages.friction``)
        self.before_physics = cfg.joint_friction.applied or bool(cfg.proxy) or bool(cfg.phases)
        self.block_from = -BLOCK
        self.python = PythonPath(estimator, controller, self.bus, self.L, self.sl, cfg, observer)
        self._calls(cfg, kernels)
        self._mujoco_c(robot)

    def _model_terms(self, robot: Robot, cfg: SimConfig, kernels: tuple[Kernel, Kernel, Kernel | None] | None) -> None:
        """Which of Pinocchio's terms the run computes each step (what the kernels read, and the
        tip for a known surface), and Pinocchio's handles."""
        terms: set[str] = set()
        if kernels is not None:
            for k in kernels:
                terms |= k.terms if k is not None else set()
        if cfg.normal_source == "surface":
            terms.add("tip")
        if cfg.phases or cfg.normal_source in normals.SOURCES:  # the tip's depth, its velocity
            terms |= {"J", "tip"}
        self.bias = "bias" in terms
        self.kinematics = "kinematics" in terms  # a task-space law's (mjforce.world.tip_terms)
        self.terms = terms
        self.want = tuple(name in terms for name in ("H", "J", "tip", "g"))
        self.none1 = np.zeros(0)  # the bias before the estimator's first step
        self.model_out: tuple[np.ndarray | None, ...] = (None,) * 4  # (H, J, g, bias) for the fused step
        dyn = robot.dynamics
        self.pm, self.pd, self.tip_frame = dyn.model, dyn.data, dyn._tip
        self.tip_placement = dyn.data.oMf[dyn._tip]  # updated in place by Pinocchio
        self.kin_view = tip_terms.views(dyn) if self.kinematics else None  # so are these

    def _memory(
        self,
        robot: Robot,
        data: mujoco.MjData,
        layout: Layout,
        cfg: SimConfig,
        task: Task,
        surface: Surface | None,
        assumed_surface: Surface | None,
        kernels: tuple[Kernel, Kernel, Kernel | None] | None,
    ) -> None:
        """The run's memory: the view of MuJoCo's data, the arena of its own arrays and the views
        of both that the stages read and write."""
        n = robot.n
        self.ctrl = data.ctrl  # a lagging motor sets it at every physics step (physics)
        self.geoms = (
            robot.surface_geom,
            robot.tip_geom,
            only_pair_collides(self.m, robot.surface_geom, robot.tip_geom),
        )
        # the contact as MuJoCo's sensor writes it (read in the compiled stage, no Python per
        # step), or, where that sensor would miss contacts, filled from the contact list
        self.from_sensor = sensor_reads_pair(self.m, robot.contact_sensor, robot.surface_geom, robot.tip_geom)
        mj_arrays = [data.qpos, data.qvel, data.site_xpos[robot.tip_site], data.xanchor[:n], data.ctrl,
                     data.qfrc_applied]  # fmt: skip
        # then, where they are there: MuJoCo's contact sensor, a freeform surface's proxy (its mocap body)
        optional = [
            data.sensordata[robot.contact_sensor : robot.contact_sensor + cs.SENSOR_WIDTH]
            if self.from_sensor
            else None,
            data.mocap_pos[int(cfg.proxy[0]) - 1] if cfg.proxy else None,
            data.mocap_quat[int(cfg.proxy[0]) - 1] if cfg.proxy else None,
            # a wrist sensor: its force and torque, and its frame's rotation
            data.sensordata[robot.ft_sensor : robot.ft_sensor + 6] if cfg.wrist is not None else None,
            data.site_xmat[robot.ft_site] if cfg.wrist is not None else None,
        ]
        self.mj, at_given = mujoco_view(data, mj_arrays + [a for a in optional if a is not None])
        at_optional, given = [], iter(at_given[len(mj_arrays) :])
        for a in optional:
            at_optional.append(next(given) if a is not None else -1)
        mj_at = np.concatenate([at_given[: len(mj_arrays)], np.array(at_optional, dtype=np.int64)])
        # the run's own arrays as parts of one vector (mjforce.compiled.arena); the names below are views
        est_k, ctrl_k, obs_k = kernels if kernels is not None else (None, None, None)
        arena = cs.run_arena(layout.new(), cfg, n, surface, assumed_surface, task.in_contact, self.from_sensor,
                             est_k, ctrl_k, obs_k)  # fmt: skip
        self.L_obs = S.observer_offsets(layout.offsets)  # the observer's kernel's view of the step vector
        self.arena = arena.data
        # the table of where things are (the parts, MuJoCo's arrays), then the C API's (_mujoco_c)
        self.A = np.concatenate([arena.where, mj_at, np.zeros(cs.N_TABLE - cs.C_FORWARD, dtype=np.int64)])
        (self.bus, self.surface, self.sensors, self.sensor_state, self.actuators, self.actuator_state, self.acc,
         self.loss, self.counts, self.contact) = (arena.view(i) for i in range(cs.SETTINGS))  # fmt: skip
        # slices of the step vector the Python code reads and writes
        o, sz = self.L, layout.sizes
        self.sl = {sig: slice(int(o[sig]), int(o[sig]) + sz[sig]) for sig in sz}
        self.bus[self.sl[S.TAU_PREV]] = 0.0  # nothing was applied before t = 0
        # views of the step vector that Pinocchio reads (the vector is never reallocated)
        self.v_qmeas, self.v_qmodel, self.v_vmodel = (self.bus[self.sl[s]] for s in (S.Q_MEAS, S.Q_MODEL, S.V_MODEL))
        self.arena_views = arena.view

    def _calls(self, cfg: SimConfig, kernels: tuple[Kernel, Kernel, Kernel | None] | None) -> None:
        """The arguments of the per-step calls that stay the same all run, bound once; which
        kernels the fused step holds."""
        est_k, ctrl_k, obs_k = kernels if kernels is not None else (None, None, None)
        self.contact_args = (self.m, self.d, *self.geoms)
        self.head = (self.arena, self.A, self.L)
        self.extras = cs.extras_of(cfg)  # None: the run compiles none of the whole tasks' code
        self.mjd, self.more = (self.m, self.d), cfg.substeps - 1
        est_kind = dispatch.number(est_k.step) if est_k is not None else dispatch.NOT_LISTED
        ctrl_kind = dispatch.number(ctrl_k.step) if ctrl_k is not None else dispatch.NOT_LISTED
        obs_kind = dispatch.number(obs_k.step) if obs_k is not None else dispatch.NOT_LISTED
        listed = est_kind != dispatch.NOT_LISTED and ctrl_kind != dispatch.NOT_LISTED
        self.fused = self.fast and listed and (obs_k is None or obs_kind != dispatch.NOT_LISTED)
        self.kinds = (est_kind, ctrl_kind, obs_kind)
        self.obs_step = None
        if est_k is not None and ctrl_k is not None:
            views = self.arena_views
            self.est_step, self.est_args = est_k.step, (self.bus, self.L, views(cs.EST_PARAMS), views(cs.EST_STATE))
            self.ctrl_step, self.ctrl_args = ctrl_k.step, (self.bus, self.L, views(cs.CTRL_PARAMS),
                                                           views(cs.CTRL_STATE))  # fmt: skip
            if obs_k is not None:
                self.obs_step, self.obs_args = obs_k.step, (self.bus, self.L_obs, views(cs.OBS_PARAMS),
                                                            views(cs.OBS_STATE))  # fmt: skip

    def _mujoco_c(self, robot: Robot) -> None:
        """MuJoCo's C API for the sensors' forward and the physics' steps (and, with two built-in
        kernels, the whole step), if it binds and its self-test gives the Python bindings' bits
        (``mjforce.compiled.mujoco_c``); else the bindings, with one warning saying why (none if
        MJFORCE_MUJOCO_C=0 turned it off)."""
        api, why = mujoco_c.api()
        if api is not None:
            why = mujoco_c.self_test(api, self.m, self.d)
        self.capi = api if not why else None
        if why and why != mujoco_c.OFF:
            self.warnings.append(f"MuJoCo's C API not used ({why}): the Python bindings instead")
        self.addresses = (self.m._address, self.d._address)
        #: the whole control step in one compiled call (``advance``): the C API, two built-in
        #: kernels, the contact from MuJoCo's sensor
        self.whole = self.capi is not None and self.fused and self.from_sensor
        if self.capi is not None:
            c = self.capi
            self.physics_args = (c.step2, c.step, *self.addresses, self.more, self.lag, self.arena, self.A, self.L,
                                 self.mj, self.extras)  # fmt: skip
            self.A[cs.C_FORWARD :] = [c.forward, c.step, c.step2, *self.addresses, self.more, int(self.lag)]

    def _bindings_from_now(self, k: int) -> None:
        """The C path's memory guard tripped (``mujoco_c.memory_ok``): the bindings from step k on
        (the same bits), said once."""
        self.capi, self.whole = None, False
        self._compile_sense()  # the bindings' sense stage (compiled before the clock for other runs)
        self.warnings.append(f"MuJoCo's C API left at t = {k * self.dt:.4f} s: MuJoCo's memory more than "
                             f"{mujoco_c.MEMORY_SHARE:.0%} used; the Python bindings from then on")  # fmt: skip

    def _compile_sense(self) -> None:
        types = cs.types_of(*self.head, self.mj, self.noise_block, 0, 0, self.extras)
        self.sense_call = cs.entry_point(cs.sense, types)

    def compile(self) -> float:
        """Compile (or load from numba's cache) every compiled stage this run will call, for its
        arguments' types, so that the run's clock times the run alone; returns the seconds."""
        t0 = time.perf_counter()
        self._next_block(0)  # what sense(0) would do first: the same draws
        n, want = self.n, self.want
        if not self.whole:  # whole steps sense and step through the fused call (cs.advance's modes)
            self._compile_sense()
            if self.capi is not None:
                self.sense_c_call = cs.entry_point(
                    cs.sense_c,
                    cs.types_of(
                        self.capi.forward, *self.addresses, *self.head, self.mj, self.noise_block, 0, 0, self.extras
                    ),
                )
                self.physics_c_call = cs.entry_point(cs.physics_c, cs.types_of(*self.physics_args))
        # Pinocchio's terms as they will come (C-ordered float64), or the empty "not asked for"
        terms = (
            np.zeros((n, n)) if want[0] else None,
            np.zeros((6, n)) if want[1] else None,
            np.zeros(3) if want[2] else None,
            np.zeros(n) if want[3] else None,
            np.zeros(n) if self.bias else None,
        )
        if self.fused:
            tip = self.tip_placement.translation if want[2] else np.zeros(0)  # a view: Pinocchio updates it
            kin = self.kin_view if self.kinematics else np.zeros(0)
            self.T = arena_table([self.arena, self.A, self.L, self.L_obs, self.mj, tip, self.ref_block,
                                  self.noise_block, self.rec, kin])  # fmt: skip
            self._tip_view = tip  # kept alive beside the table that points at it
            self.model_out = (terms[0], terms[1], *terms[3:])  # their types, until the first terms come
            args = (self.T, self.extras, *self.model_out, 0, 0, 0.0, cs.FUSED_ONLY)
            self.fused_call = cs.fused_step(*self.kinds, args)
        else:
            cs.terms_in.compile(cs.types_of(*self.head, *terms, self.kin_view))
            cs.sources.compile(cs.types_of(*self.head, self.ref_block, 0, self.extras))
            cs.record.compile(cs.types_of(*self.head, self.mj, self.rec, 0.0))
            steps = [(self.est_step, self.est_args), (self.ctrl_step, self.ctrl_args)] if self.fast else []
            if self.fast and self.obs_step is not None:
                steps.append((self.obs_step, self.obs_args))
            for step, args in steps:
                if hasattr(step, "compile"):  # a numba dispatcher, as the kernel contract asks
                    step.compile(cs.types_of(*args))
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
        """MuJoCo at t_k with the last torque still held; the truth, then the measurements
        (nothing if the whole step k - 1 did them: ``advance``)."""
        if self.sensed == k:
            return
        self.sensed = k
        if k - self.block_from >= BLOCK:
            self._next_block(k)
        if self.whole:  # MuJoCo's C API and the sense stage, by the fused call
            self._fused(k, cs.SENSE)
            return
        if self.capi is not None and self.from_sensor:  # one compiled call: MuJoCo's C API, then sense
            self.sense_c_call(self.capi.forward, *self.addresses, *self.head, self.mj, self.noise_block, k,
                              k - self.block_from, self.extras)  # fmt: skip
            return
        if self.before_physics:
            cs.friction(*self.head, self.mj, self.extras)
        mujoco.mj_forward(self.m, self.d)
        if not self.from_sensor:
            active, f, penetration = contact_force(*self.contact_args)
            self.contact[0], self.contact[1], self.contact[4] = float(active), f, -penetration
        self.sense_call(*self.head, self.mj, self.noise_block, k, k - self.block_from, self.extras)  # cs.sense

    def _next_block(self, k: int) -> None:
        """References and noise for the next BLOCK steps, vectorised."""
        self.block_from = k
        ks = np.arange(k, min(k + BLOCK, self.N))
        refs = self.task.table(ks * self.dt)
        # C-ordered float64 always: the compiled stages are called with the types of the first block
        self.ref_block = np.ascontiguousarray(np.column_stack([refs.qd, refs.qd_dot, refs.qd_ddot, refs.xd,
                                                               refs.force_N]), dtype=float)  # fmt: skip
        if self.gaussian:
            u_q, u_f = self.rng_q.standard_normal((len(ks), self.n)), self.rng_f.standard_normal(len(ks))
        else:
            u_q, u_f = self.rng_q.uniform(-1.0, 1.0, (len(ks), self.n)), self.rng_f.uniform(-1.0, 1.0, len(ks))
        columns = [u_q, u_f]
        if self.rng_w is not None:  # the wrist sensor's: three standard normals for its bias, its axes' noise
            columns.append(self.rng_w.standard_normal((len(ks), 3)))
            columns.append(self.rng_w.standard_normal((len(ks), 3)) if self.gaussian
                           else self.rng_w.uniform(-1.0, 1.0, (len(ks), 3)))  # fmt: skip
        self.noise_block = np.ascontiguousarray(np.column_stack(columns), dtype=float)
        if self.T is not None:  # the whole step's table of addresses: the new blocks
            self.T[at.T_REFS : at.T_REC + 1] = arena_table([self.ref_block, self.noise_block, self.rec])

    # -- 2. model terms --------------------------------------------------------------------------
    def model_terms(self, k: int) -> None:
        """H, J, the tip and g at the measured q, and the bias the estimator asked for in its last
        step (Pinocchio), once, for every stage that reads them; into the step vector at once,
        or by the fused step."""
        if not self.terms:
            return
        if self.fused:
            self.model_out = self._terms_at(k)  # the tip and the kinematics: read by the fused step in place
        else:
            cs.terms_in(*self.head, *self._terms(k), self.kin_view)

    def _terms(self, k: int) -> tuple[np.ndarray | None, ...]:
        """(H, J, tip, g, bias) at step k, each None if not asked for (the fused step reads the
        tip where Pinocchio keeps it: ``_terms_at``)."""
        H, J, g, bias = self._terms_at(k)
        return H, J, self.tip_placement.translation if self.want[2] else None, g, bias

    def _terms_function(self) -> Callable[[int], tuple[np.ndarray | None, ...]]:
        """The function of k giving (H, J, g, bias) (None: not asked for), with the run's handles
        bound once: it is called every control step."""
        pm, pd, frame, q, qm, vm, empty = self.pm, self.pd, self.tip_frame, self.v_qmeas, self.v_qmodel, \
            self.v_vmodel, self.none1  # fmt: skip
        want_H, want_J, want_tip, want_g = self.want
        want_bias, want_kin = self.bias, self.kinematics
        crba, jacobian, place, gravity, bias = (pin.crba, pin.computeFrameJacobian, pin.framesForwardKinematics,
                                                pin.computeGeneralizedGravity, pin.nonLinearEffects)  # fmt: skip
        kinematics = pin.forwardKinematics
        # placing the tip frame places every joint first (framesForwardKinematics), which is the
        # kinematics a task-space law reads: one call instead of two, unless the bias then moves them
        kin_placed = want_kin and want_tip and not want_J and not want_bias

        def terms_at(k: int) -> tuple[np.ndarray | None, ...]:
            H = crba(pm, pd, q) if want_H else None
            J = None
            if want_J:  # also places the tip frame
                J = jacobian(pm, pd, q, frame, _WORLD)
            elif want_tip:
                place(pm, pd, q)
            g = gravity(pm, pd, q) if want_g else None
            # C(q, v) v + g(q) at the (q, v) the estimator wrote in its last step (empty before the first)
            b = (bias(pm, pd, qm, vm) if k > 0 else empty) if want_bias else None
            if want_kin and not kin_placed:  # last: the bias moves the placements to the estimator's q
                kinematics(pm, pd, q)
            return H, J, g, b

        return terms_at

    # -- 3.-6. the estimator to the record, one compiled call ------------------------------------
    def step(self, k: int) -> None:
        self.code = self._fused(k, cs.FUSED_ONLY)

    def _fused(self, k: int, mode: int) -> int:
        """``cs.advance`` for step k in this mode (the fused step, the whole step, the physics, the
        sensors); returns the checks' code."""
        args = (self.T, self.extras, *self.model_out, k, k - self.block_from, self.d.time, mode)
        if k < 2:  # the arguments' types are settled once the bias is there (k = 1): check them then
            self.fused_call = cs.fused_step(*self.kinds, args)
        return self.fused_call(*self.kinds, *args)

    # -- 1.-8.: whole steps, one compiled call each -------------------------------------------
    def quiet_until(self, k: int, rows_every: int) -> int:
        """The first step from k on that Python must look at (``whole`` steps run before it): one
        in LOOK_EVERY (MuJoCo's warnings, a stop asked, the progress), the last, the last of a
        block of references and noise, a hand-off of rows to a live recording (every
        ``rows_every`` if > 0), and the first two (the compiled call's types checked)."""
        if not self.whole or k < 2:
            return k
        block = k if k - self.block_from >= BLOCK else self.block_from  # where step k's sensors will put it
        end = min(k + (-k) % LOOK_EVERY, self.N - 1, block + BLOCK - 1)
        if rows_every > 0:
            end = min(end, k + (-k) % rows_every)
        return end

    def advance(self, k: int, end: int) -> int:
        """Steps k .. end - 1 whole (``whole``): each its model terms (Pinocchio, here), then one
        compiled call (``cs.advance``) from the estimator to the next step's sensors. Returns the
        step reached: ``end`` (its sensors done), or a step whose checks found something, which
        ran to its record (its code in ``self.code``) and is the verdict's next."""
        self.sense(k)  # if the step before was one Python looked at
        call, kinds, d, terms, T, extras = self.fused_call, self.kinds, self.d, self._terms_at, self.T, self.extras
        i0, j, whole = self.block_from, k, cs.WHOLE
        try:
            for j in range(k, end):
                code = call(*kinds, T, extras, *terms(j), j, j - i0, d.time, whole)
                if code != cs.OK:
                    self.code, self.sensed = code, j
                    return j
        except Exception:
            self.failed_at = j  # the loop says which step failed
            raise
        self.sensed = end
        return end

    # -- 3. estimator ----------------------------------------------------------------------------
    def estimate(self, k: int) -> None:
        if self.fast:
            self.est_step(*self.est_args)
            if self.obs_step is not None:
                self.obs_step(*self.obs_args)
        else:
            self.python.estimate()

    # -- 4. references and sources ---------------------------------------------------------------
    def sources(self, k: int) -> None:
        cs.sources(*self.head, self.ref_block, k - self.block_from, self.extras)

    # -- 5. controller ---------------------------------------------------------------------------
    def control(self, k: int) -> None:
        if self.fast:
            self.ctrl_step(*self.ctrl_args)
        else:
            self.python.control()

    # -- 6. record -----------------------------------------------------------------------------
    def record(self, k: int) -> None:
        """The torque through the motor models into MuJoCo's ctrl; the checks (divergence, contact
        loss); the step into the metrics' sums (every step) and into the record (one in
        record_every)."""
        self.code = cs.record(*self.head, self.mj, self.rec, self.d.time)

    # -- 7. verdict ------------------------------------------------------------------------------
    def verdict(self, k: int) -> None:
        """Whether this step ends the run (divergence, Ctrl-C, contact loss): the compiled checks'
        code, in words (``mjforce.engine.verdict``); the step that ends a run is always recorded."""
        code = self.code
        if code != cs.OK or k % LOOK_EVERY == 0:  # the rare cases, and MuJoCo's warnings now and then
            if self.capi is not None and not mujoco_c.memory_ok(self.d):
                self._bindings_from_now(k)
            if code == cs.CONTACT_LOST:
                lost = verdict.contact_lost(self.loss[0], self.bus[self.L[S.T]])
                if self.cfg.contact_loss_fails:
                    self.status, self.reason = "contact_lost", lost
                else:
                    self.warnings.append(lost)
            reason = verdict.divergence(code, self.bus, self.sl, self.cfg.max_joint_velocity_rad_s, self.d)
            if reason:
                self.status, self.reason = "diverged", reason
        if self.stop is not None and not self.reason and k % LOOK_EVERY == 0 and (asked := self.stop()):
            # the stop's own words where it gives them (the CLI names the signal)
            self.status, self.reason = "interrupted", asked if isinstance(asked, str) else "stop() asked for it"
        self.last = bool(self.reason) or k == self.N - 1
        if self.last and k % self.cfg.record_every != 0:
            self.rec[int(self.counts[0])] = self.bus[: self.lay.recorded]
            self.counts[0] += 1

    @property
    def rows(self) -> int:
        """Rows recorded so far."""
        return int(self.counts[0])

    # -- 8. physics ------------------------------------------------------------------------------
    def physics(self, k: int) -> None:
        """MuJoCo to t_(k+1) with the new torque held. mj_forward in ``sense`` did this step's
        position and velocity stages, so mj_step2 finishes the first physics step."""
        if self.whole:  # through MuJoCo's C API, by the fused call
            self._fused(k, cs.PHYSICS)
            return
        if self.capi is not None:  # one compiled call through MuJoCo's C API, the same steps
            self.physics_c_call(*self.physics_args)
            return
        mujoco.mj_step2(*self.mjd)  # the torque is in MuJoCo's ctrl already (record)
        if not (self.lag or self.before_physics):  # the torque is held over the whole period
            if self.more:
                mujoco.mj_step(*self.mjd, self.more)
            return
        for _ in range(self.more):  # a lagging motor, a joint friction law: their force at every physics step
            if self.lag:
                apply(self.bus, self.L, self.actuators, self.actuator_state, self.ctrl, False)
            if self.before_physics:
                cs.friction(*self.head, self.mj, self.extras)
            mujoco.mj_step(*self.mjd)

    stop = None  # set by the loop: a callable that asks the run to stop
    code = cs.OK  # what the record stage's checks found this step
    sensed = -1  # the step whose sensors are done
    failed_at = -1  # the step a whole step's exception came from
    T: np.ndarray | None = None  # the fused step's arrays by address (mjforce.compiled.arena.table)
