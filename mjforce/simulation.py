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
from mjforce.sensors import read_contact
from mjforce.surface import Surface
from mjforce.task import Task

FORCE_SOURCES = ("sensor", "estimator", "none")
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
    status: str = "ok"  #: "ok", "diverged" or "interrupted"
    reason: str = ""
    t_end_s: float = 0.0
    wall_time_s: float = 0.0
    info: dict[str, object] = field(default_factory=dict)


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

    def _allocate(self, N: int) -> dict[str, np.ndarray]:
        n, dim = self.robot.n, self.dim
        nan = np.nan

        def a(*shape: int, fill: float = nan, dtype: type = float) -> np.ndarray:
            return np.full((N, *shape), fill, dtype=dtype)

        return {
            "t_s": a(),
            "q_rad": a(n),
            "q_meas_rad": a(n),
            "qd_rad": a(n),
            "qdot_rad_s": a(n),
            "qdot_hat_rad_s": a(n),
            "qd_dot_rad_s": a(n),
            "tau_Nm": a(n),
            "x_m": a(dim),
            "xd_m": a(dim),
            "force_N": a(),
            "force_d_N": a(),
            "force_hat_N": a(),
            "force_meas_N": a(),
            "force_used_N": a(),
            "normal": a(dim),
            "normal_hat": a(dim),
            "normal_used": a(dim),
            "penetration_m": a(),
            "surface_distance_m": a(),
            "in_contact": a(fill=0, dtype=bool),
        }

    def run(
        self,
        progress: Callable[[int], None] | None = None,
        stop: Callable[[], bool] | None = None,
        rows: Callable[[dict[str, np.ndarray], int], None] | None = None,
        rows_every: int = 0,
    ) -> Result:
        """Run to the end, or until it diverges or ``stop()`` returns True.

        ``progress(k)`` is called every 100 control steps with the step reached.
        ``rows(arrays, k)`` is handed the recording arrays, filled up to row k (exclusive),
        every ``rows_every`` steps (if > 0) and once at the end: a live recording reads them.
        """
        cfg, robot, m, d = self.config, self.robot, self.robot.mj, self.data
        dyn, surf, dim = robot.dynamics, self.surface, self.dim
        n, N, sub = robot.n, cfg.steps + 1, cfg.substeps
        rng = np.random.default_rng(cfg.seed)
        S = self._allocate(N)
        mujoco.mj_resetData(m, d)
        d.qpos[:] = self.q0
        self.estimator.reset()
        self.controller.reset()
        tau_prev = np.zeros(n)
        status, reason, k_done = "ok", "", -1
        uses_truth = type(self.estimator).uses_truth
        wall0 = time.perf_counter()
        for k in range(N):
            t = k * cfg.control_dt_s
            # 1. sensors (the torque of the last period still held)
            mujoco.mj_forward(m, d)
            q = d.qpos.copy()
            qdot = d.qvel.copy()
            q_meas = q + cfg.position_noise_rad * rng.uniform(-1, 1, n) if cfg.position_noise_rad else q
            contact = read_contact(m, d, robot.surface_geom, robot.tip_geom)
            x = d.site_xpos[robot.tip_site][:dim].copy()
            f_true = contact.normal_force_N
            f_meas = None
            if cfg.force_sensor:
                f_meas = f_true + (cfg.force_noise_N * rng.uniform(-1, 1) if cfg.force_noise_N else 0.0)
            n_true = surf.normal(x) if surf is not None else np.full(dim, np.nan)
            truth = GroundTruth(qdot, f_true, n_true, contact.active) if uses_truth else None
            # 2. estimator
            est = self.estimator.update(Measurement(t, q_meas, tau_prev, f_meas, truth))
            # 3. references and sources
            ref = self.task.reference(t)
            force = {"sensor": f_meas, "estimator": est.force_N, "none": None}[cfg.force_source]
            if cfg.normal_source == "surface":
                normal = surf.normal(dyn.tip_position(q_meas)[:dim])
            else:
                normal = est.normal if cfg.normal_source == "estimator" else None
            # 4. controller
            tau = np.asarray(self.controller.update(ControlInput(t, q_meas, est.qdot, force, normal, ref)))
            # 5. record
            S["t_s"][k] = t
            S["q_rad"][k], S["q_meas_rad"][k], S["qd_rad"][k] = q, q_meas, ref.qd
            S["qdot_rad_s"][k], S["qdot_hat_rad_s"][k], S["qd_dot_rad_s"][k] = (
                qdot,
                est.qdot,
                ref.qd_dot,
            )
            S["tau_Nm"][k] = tau
            S["x_m"][k], S["xd_m"][k] = x, ref.xd[:dim]
            S["force_N"][k], S["force_d_N"][k] = f_true, ref.force_N
            if est.force_N is not None:
                S["force_hat_N"][k] = est.force_N
            if f_meas is not None:
                S["force_meas_N"][k] = f_meas
            if force is not None:
                S["force_used_N"][k] = force
            S["normal"][k] = n_true
            if est.normal is not None:
                S["normal_hat"][k] = est.normal
            if normal is not None:
                S["normal_used"][k] = normal
            S["penetration_m"][k] = contact.penetration_m
            S["surface_distance_m"][k] = surf.distance(x) if surf is not None else np.nan
            S["in_contact"][k] = contact.active
            k_done = k
            # divergence and interruption
            reason = self._diverged(q, qdot, tau, est.qdot, d)
            if reason:
                status = "diverged"
                break
            if stop is not None and stop():
                status, reason = "interrupted", "stopped by the user"
                break
            if progress is not None and k % 100 == 0:
                progress(k)
            if rows is not None and rows_every > 0 and k > 0 and k % rows_every == 0:
                rows(S, k + 1)
            if k == N - 1:
                break
            # 6. physics, torque held
            d.ctrl[:] = tau
            mujoco.mj_step(m, d, sub)
            tau_prev = tau
        if progress is not None:
            progress(k_done)
        wall = time.perf_counter() - wall0
        if rows is not None:
            rows(S, k_done + 1)
        series = {key: v[: k_done + 1] for key, v in S.items()}
        return Result(series, status, reason, k_done * cfg.control_dt_s, wall)

    def _diverged(self, q, qdot, tau, qdot_hat, d: mujoco.MjData) -> str:
        for name, v in (
            ("joint position", q),
            ("joint velocity", qdot),
            ("torque", tau),
            ("velocity estimate", qdot_hat),
        ):
            if not np.all(np.isfinite(v)):
                return f"{name} is not finite"
        vmax = float(np.max(np.abs(qdot)))
        if vmax > self.config.max_joint_velocity_rad_s:
            return f"joint velocity {vmax:.3g} rad/s exceeds the bound {self.config.max_joint_velocity_rad_s:g} rad/s"
        for w in (
            mujoco.mjtWarning.mjWARN_BADQACC,
            mujoco.mjtWarning.mjWARN_BADQVEL,
            mujoco.mjtWarning.mjWARN_BADQPOS,
        ):
            if d.warning[int(w)].number > 0:
                return f"MuJoCo warning {w.name} (the physics became unstable)"
        return ""


def is_finite_number(x: object) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)
