"""The simulation loop: MuJoCo physics, with estimator and controller plugins per control step.

Each control step k, at t_k = k * control_dt, in this order:

1. sensors: MuJoCo is brought to t_k (``mj_forward`` with the torque still
   held), the measured joint positions (plus optional noise) and contact
   force (if the scenario has a force sensor) are read, and the ground truth
   beside them;
2. the estimator updates;
3. the task gives its references, and the force and normal the controller
   uses are taken from their sources (sensor or estimator; the known surface
   or an estimator);
4. the controller computes the torque;
5. the step is recorded, truth beside every estimate;
6. MuJoCo steps control_dt / physics_dt physics steps with the torque held.

Only this module and ``mjforce.sensors`` touch MuJoCo. Everything is
recorded into arrays allocated before the run.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import mujoco
import numpy as np

from mjforce.controller import ControlInput, Controller
from mjforce.estimator import Estimator, GroundTruth, Measurement
from mjforce.model import Robot
from mjforce.sensors import contact_force
from mjforce.surface import Surface
from mjforce.task import Task

FORCE_SOURCES = ("sensor", "estimator", "none")
CONTACT_GRACE_S = 0.1  #: contact may be made during the first 0.1 s
REFERENCE_BLOCK = 10_000  #: control steps of references computed at a time
NORMAL_SOURCES = ("surface", "estimator", "none")


@dataclass(frozen=True)
class SimConfig:
    """Rates, sources and safety limits of one run (SI).

    Attributes:
        physics_dt_s: MuJoCo's time step.
        control_dt_s: control period; a whole multiple of physics_dt_s.
        duration_s: simulated time.
        force_sensor: the robot has a contact-force sensor.
        force_source: where the controller's force comes from: "sensor", "estimator", "none".
        normal_source: where its surface normal comes from: "surface" (known), "estimator", "none".
        position_noise_rad: bound of the uniform noise on measured positions.
        force_noise_N: bound of the uniform noise on the measured force.
        seed: seed of the noise generator.
        max_joint_velocity_rad_s: a faster joint means the run diverged.
        record_every: record one control step in this many (long runs); 1 records all.
        contact_loss_limit_s: in a contact task, this much time out of contact in all (after the
            first 0.1 s) is reported: a warning, or the end of the run if contact_loss_fails.
        contact_loss_fails: losing contact that long ends the run with status "contact_lost".
    """

    physics_dt_s: float = 1e-4
    control_dt_s: float = 1e-3
    duration_s: float = 10.0
    force_sensor: bool = True
    force_source: str = "sensor"
    normal_source: str = "surface"
    position_noise_rad: float = 0.0
    force_noise_N: float = 0.0
    seed: int = 0
    max_joint_velocity_rad_s: float = 50.0
    record_every: int = 1
    contact_loss_limit_s: float = 0.2
    contact_loss_fails: bool = False

    @property
    def substeps(self) -> int:
        return round(self.control_dt_s / self.physics_dt_s)

    @property
    def steps(self) -> int:
        """Number of control periods; the run records steps + 1 samples (t = 0 included)."""
        return round(self.duration_s / self.control_dt_s)


@dataclass
class Result:
    """A finished (or stopped) run: its time series and how it ended."""

    series: dict[str, np.ndarray]
    status: str = "ok"  #: "ok", "diverged", "contact_lost", "failed" or "interrupted"
    reason: str = ""
    t_end_s: float = 0.0
    wall_time_s: float = 0.0
    warnings: list[str] = field(default_factory=list)


class Simulation:
    """One closed loop: robot, surface, task, estimator and controller."""

    def __init__(
        self,
        robot: Robot,
        surface: Surface | None,
        task: Task,
        estimator: Estimator,
        controller: Controller,
        config: SimConfig,
        q0: np.ndarray | None = None,
    ) -> None:
        self.robot, self.surface, self.task = robot, surface, task
        self.estimator, self.controller, self.config = estimator, controller, config
        m = robot.mj
        m.opt.timestep = config.physics_dt_s
        self.data = mujoco.MjData(m)
        self.q0 = task.reference(0.0).qd if q0 is None else np.asarray(q0, dtype=float)
        self.dim = surface.dim if surface is not None else 2

    def series_spec(self) -> dict[str, tuple[tuple[int, ...], type]]:
        """Every recorded series: (shape of one row, dtype)."""
        n, dim = self.robot.n, self.dim
        joints, scalar = (n,), ()
        spec: dict[str, tuple[tuple[int, ...], type]] = {"t_s": (scalar, float)}
        for name in ("q_rad", "q_meas_rad", "qd_rad", "qdot_rad_s", "qdot_hat_rad_s", "qd_dot_rad_s", "tau_Nm"):
            spec[name] = (joints, float)
        spec["x_m"] = ((dim,), float)
        spec["joints_m"] = ((n, 3), float)
        spec["xd_m"] = ((dim,), float)
        for name in ("force_N", "force_d_N", "force_hat_N", "force_meas_N", "force_used_N"):
            spec[name] = (scalar, float)
        for name in ("normal", "normal_hat", "normal_used"):
            spec[name] = ((dim,), float)
        spec["penetration_m"] = (scalar, float)
        spec["surface_distance_m"] = (scalar, float)
        spec["in_contact"] = (scalar, bool)
        return spec

    @property
    def record_rows(self) -> int:
        """Rows the run records: one every ``record_every`` control steps, plus the last step."""
        return self.config.steps // self.config.record_every + 2

    def row_bytes(self) -> int:
        """Bytes of one recorded row, every series together."""
        return sum(math.prod(shape) * np.dtype(dt).itemsize for shape, dt in self.series_spec().values())

    def _allocate(self) -> dict[str, np.ndarray]:
        N = self.record_rows
        return {
            name: np.full((N, *shape), False if dt is bool else np.nan, dtype=dt)
            for name, (shape, dt) in self.series_spec().items()
        }

    def run(
        self,
        progress: Callable[[int], None] | None = None,
        stop: Callable[[], bool] | None = None,
        rows: Callable[[dict[str, np.ndarray], int], None] | None = None,
        rows_every: int = 0,
        profile: dict[str, float] | None = None,
    ) -> Result:
        """Run to the end, or until it diverges or ``stop()`` returns True.

        ``progress(k)`` is called every 100 control steps with the step reached.
        ``rows(arrays, k)`` is handed the recording arrays, filled up to row k (exclusive),
        every ``rows_every`` steps (if > 0) and once at the end: a live recording reads them.
        ``profile``, if given, receives the seconds spent in each stage (for the benchmark).
        """
        cfg, robot, m, d = self.config, self.robot, self.robot.mj, self.data
        dyn, surf, dim = robot.dynamics, self.surface, self.dim
        n, N, sub = robot.n, cfg.steps + 1, cfg.substeps
        dt, every = cfg.control_dt_s, cfg.record_every
        rng = np.random.default_rng(cfg.seed)
        # one row every `every` control steps, plus one for the last step; memory grows with
        # the rows recorded, not with the steps simulated
        S = self._allocate()
        ks = np.zeros(len(S["t_s"]), dtype=np.int64)  # the control step of each row
        # references are computed ahead in blocks (vectorised), so a long run never holds them all
        refs, refs_from = None, 0
        mujoco.mj_resetData(m, d)
        d.qpos[:] = self.q0
        self.estimator.reset()
        self.controller.reset()
        tau_prev = np.zeros(n)
        status, reason, k_done, j = "ok", "", -1, -1
        warnings: list[str] = []
        contact_task, out_of_contact, warned = self.task.in_contact, 0.0, False
        uses_truth = type(self.estimator).uses_truth
        pos_noise, force_noise = cfg.position_noise_rad, cfg.force_noise_N
        site, g_surf, g_tip = robot.tip_site, robot.surface_geom, robot.tip_geom
        clock = time.perf_counter
        stages = dict.fromkeys(("physics", "sensors", "estimator", "controller", "record"), 0.0)
        nan_normal = np.full(dim, np.nan)
        # the record's arrays as locals: the loop writes one row of each per step
        r_t, r_q, r_qm, r_qdot = S["t_s"], S["q_rad"], S["q_meas_rad"], S["qdot_rad_s"]
        r_qhat, r_tau, r_x, r_f = S["qdot_hat_rad_s"], S["tau_Nm"], S["x_m"], S["force_N"]
        r_fhat, r_fmeas, r_fused = S["force_hat_N"], S["force_meas_N"], S["force_used_N"]
        r_n, r_nhat, r_nused = S["normal"], S["normal_hat"], S["normal_used"]
        r_pen, r_in, r_joints = S["penetration_m"], S["in_contact"], S["joints_m"]
        wall0 = clock()
        for k in range(N):
            try:
                t = k * dt
                # 1. sensors (the torque of the last period still held)
                c0 = clock()
                mujoco.mj_forward(m, d)
                q = d.qpos.copy()
                qdot = d.qvel.copy()
                q_meas = q + pos_noise * rng.uniform(-1, 1, n) if pos_noise else q
                active, f_true, penetration = contact_force(m, d, g_surf, g_tip)
                x = d.site_xpos[site][:dim].copy()
                f_meas = None
                if cfg.force_sensor:
                    f_meas = f_true + force_noise * rng.uniform(-1, 1) if force_noise else f_true
                n_true = surf.normal(x) if surf is not None else nan_normal
                truth = GroundTruth(qdot, f_true, n_true, active) if uses_truth else None
                # 2. estimator
                c1 = clock()
                est = self.estimator.update(Measurement(t, q_meas, tau_prev, f_meas, truth))
                # 3. references and sources
                c2 = clock()
                if refs is None or k - refs_from >= REFERENCE_BLOCK:
                    refs_from = k
                    refs = self.task.table(np.arange(k, min(k + REFERENCE_BLOCK, N)) * dt)
                ref = refs.at(k - refs_from)
                force = (
                    f_meas if cfg.force_source == "sensor" else est.force_N if cfg.force_source == "estimator" else None
                )
                if cfg.normal_source == "surface":
                    normal = surf.normal(dyn.tip_position(q_meas)[:dim])
                else:
                    normal = est.normal if cfg.normal_source == "estimator" else None
                # 4. controller
                tau = np.asarray(self.controller.update(ControlInput(t, q_meas, est.qdot, force, normal, ref)))
                # divergence and interruption: the step that ends a run is always recorded
                c3 = clock()
                k_done = k
                reason = self._diverged(k, q, qdot, tau, est.qdot, d)
                if reason:
                    status = "diverged"
                elif stop is not None and stop():
                    status, reason = "interrupted", "stopped by the user"
                elif contact_task and t >= CONTACT_GRACE_S and not active:
                    out_of_contact += dt  # counted like the metric contact_lost_s
                    if out_of_contact >= cfg.contact_loss_limit_s - 1e-12 and not warned:
                        lost = f"out of contact for {out_of_contact:.3g} s in all by t = {t:.3f} s"
                        if cfg.contact_loss_fails:
                            status, reason = "contact_lost", lost
                        else:
                            warnings.append(lost)
                            warned = True
                last = bool(reason) or k == N - 1
                # 5. record
                if k % every == 0 or last:
                    j += 1
                    ks[j] = k
                    r_t[j] = t
                    r_q[j] = q
                    r_qm[j] = q_meas
                    r_qdot[j] = qdot
                    r_qhat[j] = est.qdot
                    r_tau[j] = tau
                    r_x[j] = x
                    r_joints[j] = d.xanchor  # MuJoCo's joint positions, to draw the arm
                    r_f[j] = f_true
                    if est.force_N is not None:
                        r_fhat[j] = est.force_N
                    if f_meas is not None:
                        r_fmeas[j] = f_meas
                    if force is not None:
                        r_fused[j] = force
                    r_n[j] = n_true
                    if est.normal is not None:
                        r_nhat[j] = est.normal
                    if normal is not None:
                        r_nused[j] = normal
                    r_pen[j] = penetration
                    r_in[j] = active
                if last:
                    break
                if progress is not None and k % 100 == 0:
                    progress(k)
                if rows is not None and rows_every > 0 and k > 0 and k % rows_every == 0:
                    self._fill_references(S, ks, j + 1, dt)
                    rows(S, j + 1)
                c4 = clock()
                # 6. physics, torque held; mj_forward above already did this step's position and
                # velocity stages, so mj_step2 finishes the first physics step with the new torque
                d.ctrl[:] = tau
                mujoco.mj_step2(m, d)
                if sub > 1:
                    mujoco.mj_step(m, d, sub - 1)
                tau_prev = tau
                if profile is not None:
                    c5 = clock()
                    stages["sensors"] += c1 - c0
                    stages["estimator"] += c2 - c1
                    stages["controller"] += c3 - c2
                    stages["record"] += c4 - c3
                    stages["physics"] += c5 - c4
            except Exception as e:  # a plugin (or the physics) failed: keep what is recorded
                status, reason = "failed", f"{type(e).__name__} at t = {k * dt:.4f} s: {e}"
                break
        if progress is not None:
            progress(k_done)
        wall = clock() - wall0
        rows_done = j + 1
        self._fill_references(S, ks, rows_done, dt)
        if surf is not None:
            S["surface_distance_m"][:rows_done] = np.linalg.norm(S["x_m"][:rows_done] - surf._c, axis=1) - surf.radius
        if rows is not None:
            rows(S, rows_done)
        if profile is not None:
            profile.update(stages)
        series = {key: v[:rows_done] for key, v in S.items()}
        return Result(series, status, reason, k_done * dt, wall, warnings)

    def _fill_references(self, S: dict[str, np.ndarray], ks: np.ndarray, rows: int, dt: float) -> None:
        """The references of the recorded steps, in one vectorised go (the same function the
        loop used, at the same instants, so the same numbers)."""
        refs = self.task.table(ks[:rows] * dt)
        S["qd_rad"][:rows] = refs.qd
        S["qd_dot_rad_s"][:rows] = refs.qd_dot
        S["xd_m"][:rows] = refs.xd
        S["force_d_N"][:rows] = refs.force_N

    def _diverged(
        self, k: int, q: np.ndarray, qdot: np.ndarray, tau: np.ndarray, qdot_hat: np.ndarray, d: mujoco.MjData
    ) -> str:
        """Why the run must stop now, or "". Cheap checks each step, the detail only on failure."""
        v2 = qdot @ qdot
        if not math.isfinite(q @ q + v2 + tau @ tau + qdot_hat @ qdot_hat):
            for name, v in (
                ("joint position", q),
                ("joint velocity", qdot),
                ("torque", tau),
                ("velocity estimate", qdot_hat),
            ):
                if not np.all(np.isfinite(v)):
                    return f"{name} is not finite"
        vmax = self.config.max_joint_velocity_rad_s
        if v2 > vmax * vmax:
            fastest = float(np.max(np.abs(qdot)))
            if fastest > vmax:
                return f"joint velocity {fastest:.3g} rad/s exceeds the bound {vmax:g} rad/s"
        # on a bad state MuJoCo warns and resets the data, which sets its clock back to 0
        if abs(d.time - k * self.config.control_dt_s) > 0.5 * self.config.physics_dt_s or (
            k % 50 == 0 and d.warning.number[_BAD_STATE].any()
        ):
            w = next((w for w in _BAD_STATE_NAMES if d.warning.number[int(w)] > 0), None)
            what = w.name if w is not None else "a reset of the simulation"
            return f"MuJoCo warning {what} (the physics became unstable)"
        return ""


_BAD_STATE_NAMES = (
    mujoco.mjtWarning.mjWARN_BADCTRL,  # a torque MuJoCo refused (and replaced by zero)
    mujoco.mjtWarning.mjWARN_BADQACC,
    mujoco.mjtWarning.mjWARN_BADQVEL,
    mujoco.mjtWarning.mjWARN_BADQPOS,
)
_BAD_STATE = np.array([int(w) for w in _BAD_STATE_NAMES])
