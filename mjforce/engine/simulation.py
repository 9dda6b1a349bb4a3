"""The simulation loop: MuJoCo physics, with estimator and controller plugins per control step.

Each control step k, at t_k = k * control_dt, runs the stages of
``mjforce.engine.stages`` in this order:

1. sensors: MuJoCo is brought to t_k (``mj_forward`` with the torque still
   held), the truth is read (joint positions and velocities, the contact),
   and the measurements made from it (positions plus optional noise, the
   contact force if the scenario has a force sensor);
2. model terms: H, J, the tip and g at the measured positions (Pinocchio),
   once, for every stage that reads them;
3. the estimator updates, then the observer if the scenario has one (a second estimator,
   given the first's velocity);
4. the task gives its references, and the force and normal the controller
   uses are taken from their sources (sensor or estimator; the known surface
   or an estimator);
5. the controller computes the torque;
6. record: the torque goes through the motor models to MuJoCo, the run is
   checked (divergence, contact loss), the step is added to the metrics'
   sums and, one step in ``record_every``, recorded, truth beside every
   estimate;
7. verdict: what the checks found, in words; Ctrl-C; whether the run ends;
8. MuJoCo steps control_dt / physics_dt physics steps with the torque held.

Every stage reads and writes one vector of the step's signals
(``mjforce.compiled.signals``). The estimator and controller run either their
``update()`` (the Python path) or their compiled kernels (the fast path,
``mjforce.compiled.kernel``): the fast path is taken when both plugins offer a kernel,
unless ``SimConfig.loop`` says otherwise; with two built-in kernels, stages
3-6 run as one compiled call. The other stages are the same on both paths.

With two built-in kernels, MuJoCo's C API bound (``mjforce.compiled.mujoco_c``) and the
contact read from MuJoCo's sensor, most steps run **whole**: Pinocchio's terms in Python,
then one compiled call from the estimator through the physics to the next step's sensors
(``Stages.advance``). Python looks at one step in ``LOOK_EVERY`` (50; MuJoCo's warnings, a
stop asked, the progress, the C path's memory guard), the last, the last of a block of
references and noise, and a hand-off of rows to a live recording: those run stage by stage as
above, and a whole step whose checks find something hands its verdict to Python too. The same
bits either way (tests/test_fast_path.py, tests/test_mujoco_c.py).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import mujoco
import numpy as np

from mjforce.compiled.signals import Layout
from mjforce.engine import compiled_stages as cs
from mjforce.engine import phases
from mjforce.engine.config import SimConfig
from mjforce.engine.metrics import finish
from mjforce.engine.stages import FUSED, WHOLE, Stages
from mjforce.plugins.controller import Controller
from mjforce.plugins.estimator import Estimator
from mjforce.world import elastic, freeform
from mjforce.world.model import Robot
from mjforce.world.surface import Surface
from mjforce.world.task import Task

__all__ = ["Result", "Simulation"]

#: the stages a profile times, the fused and whole ones included (physics too)
STAGES = ("sensors", "model terms", "estimator", "sources", "controller", "record", FUSED, "verdict", WHOLE)


#: compiling that takes longer than this is said (a first run, or changed code), s
COMPILE_NOTICE_S = 2.0
COMPILE_NOTICE = "compiling kernels (first run only: numba caches them; up to about a minute)"
#: the run measures its own rate over this long before it says how long it has to go, s
RATE_AFTER_S = 3.0
#: a run predicted (mjforce.scenario.budget) or measured to take longer than this says so, s
LONG_RUN_S = 60.0


def duration_text(seconds: float) -> str:
    """A duration as a person reads it: seconds, minutes or hours."""
    if seconds < 120:
        return f"{seconds:.0f} s"
    if seconds < 7200:
        return f"{seconds / 60:.0f} min"
    return f"{seconds / 3600:.3g} hours"


@dataclass
class Result:
    """A finished (or stopped) run: its time series and how it ended."""

    series: dict[str, np.ndarray]
    status: str = "ok"  #: "ok", "diverged", "contact_lost", "failed" or "interrupted"
    reason: str = ""
    t_end_s: float = 0.0
    wall_time_s: float = 0.0  #: the loop's wall time, compilation excepted
    warnings: list[str] = field(default_factory=list)
    metrics: dict[str, Any] = field(default_factory=dict)  #: from every control step (mjforce.engine.metrics)
    fast_path: bool = False  #: the plugins ran as compiled kernels
    compile_s: float = 0.0  #: compiling (or loading) the run's kernels, before the clock of wall_time_s
    #: the steps ran whole, one compiled call each through MuJoCo's C API (mjforce.engine.stages)
    whole_steps: bool = False


class Simulation:
    """One closed loop: robot, surface (MuJoCo's), task, estimator and controller."""

    def __init__(
        self,
        robot: Robot,
        surface: Surface | None,
        task: Task,
        estimator: Estimator,
        controller: Controller,
        config: SimConfig,
        q0: np.ndarray | None = None,
        assumed_surface: Surface | None = None,
        observer: Estimator | None = None,
    ) -> None:
        self.robot, self.surface, self.task = robot, surface, task
        #: the surface the plan and the known-surface normal assume (mjforce.world.surface_error); the
        #: true one (``surface``) unless the scenario sets a surface error
        self.assumed_surface = surface if assumed_surface is None else assumed_surface
        self.estimator, self.controller, self.config = estimator, controller, config
        #: the optional second estimator, given the first's velocity (the scenario's [observer])
        self.observer = observer
        m = robot.mj
        m.opt.timestep = config.physics_dt_s
        self.data = mujoco.MjData(m)
        self.q0 = task.reference(0.0).qd if q0 is None else np.asarray(q0, dtype=float)
        self.dim = surface.dim if surface is not None else 2
        self.layout = Layout(robot.n, self.dim)

    def series_spec(self) -> dict[str, tuple[tuple[int, ...], type]]:
        """Every recorded series: (shape of one row, dtype)."""
        return self.layout.series_spec()

    @property
    def record_rows(self) -> int:
        """Rows the run records: one every ``record_every`` control steps, plus the last step."""
        return self.config.record_rows

    def row_bytes(self) -> int:
        """Bytes of one recorded row, every series together (the step vector's recorded part)."""
        return 8 * self.layout.recorded

    def kernels(self) -> tuple[Any, Any, Any]:
        """The plugins' compiled kernels (fresh state): estimator, controller and observer (None
        without one); all None if a plugin has none."""
        e, c = self.estimator.compiled(), self.controller.compiled()
        o = self.observer.compiled() if self.observer is not None else None
        if e is None or c is None or (self.observer is not None and o is None):
            return None, None, None
        return e, c, o

    def run(
        self,
        progress: Callable[[int], None] | None = None,
        stop: Callable[[], bool] | None = None,
        rows: Callable[[dict[str, np.ndarray], int], None] | None = None,
        rows_every: int = 0,
        profile: dict[str, float] | None = None,
        say: Callable[[str], None] | None = None,
    ) -> Result:
        """Run to the end, or until it diverges or ``stop()`` returns True.

        ``progress(k)`` is called every 100 control steps with the step reached.
        ``say(text)``, if given, is told when compiling the kernels takes a while, and, after the
        run's first seconds, how long it has to go when that is more than a minute.
        ``rows(series, j)`` is handed the record's first j rows as series, every ``rows_every``
        control steps (if > 0) and once at the end: a live recording reads them.
        ``profile``, if given, receives the seconds spent in each stage (for the benchmark).
        """
        cfg, m, d = self.config, self.robot.mj, self.data
        kernels = self.kernels() if cfg.loop != "python" else (None, None, None)
        if cfg.loop == "fast" and kernels[0] is None:
            raise ValueError("simulation.loop = 'fast', but a plugin has no compiled kernel")
        fast = kernels[0] is not None
        mujoco.mj_resetData(m, d)
        elastic.set_rest(m, d, self.q0)  # an elastic joint's spring already holds its link
        if cfg.proxy:  # a freeform surface's proxy under the tip from the start (the loop moves it after)
            freeform.place(m, d, self.surface, self.robot.tip_site, self.robot.tip_radius)
        for plugin in (self.estimator, self.controller, self.observer):
            if plugin is not None:
                plugin.reset()
        st = Stages(self.robot, d, self.layout, cfg, self.task, self.surface, self.assumed_surface, self.estimator,
                    self.controller, kernels if fast else None, self.observer)  # fmt: skip
        st.stop = stop
        named = st.stages()
        stages = [f for _, f in named]
        physics, advance = st.physics, st.advance
        clock = time.perf_counter
        spent: dict[str, float] = {}
        if profile is not None:
            spent = dict.fromkeys([*(name for name, _ in named), "physics"], 0.0)
            stages = [_timed(f, spent, name) for name, f in named]
            physics = _timed(physics, spent, "physics")
            if st.whole:  # Pinocchio's terms timed where they are computed, the whole steps' call apart
                spent[WHOLE] = 0.0
                stages = [f if name == "model terms" else g for (name, f), g in zip(named, stages, strict=True)]
                st._terms_at = _timed(st._terms_at, spent, "model terms")
                advance = _timed_whole(advance, spent, WHOLE)
        notice = None
        if say is not None:  # said only if compiling takes a while: a first run, or changed code
            notice = threading.Timer(COMPILE_NOTICE_S, say, [COMPILE_NOTICE])
            notice.daemon = True
            notice.start()
        compile_s = st.compile()
        if notice is not None:
            notice.cancel()
        N, k_done, k = st.N, -1, 0
        whole = st.whole
        wall0 = clock()
        told = say is None
        while k < N:
            try:
                # whole steps, one compiled call each, up to the next step Python looks at
                end = st.quiet_until(k, rows_every)
                if end > k:
                    k = advance(k, end)
                if k < end:  # a whole step's checks found something: its verdict, then as below
                    st.verdict(k)
                else:
                    for stage in stages:
                        stage(k)
                k_done = k
                if st.last:
                    break
                if k % 100 == 0:
                    if progress is not None:
                        progress(k)
                    if not told and clock() - wall0 > RATE_AFTER_S:  # the run's own rate, said once
                        told = True
                        left = (N - k) * (clock() - wall0) / (k + 1)
                        if left > LONG_RUN_S:
                            say(f"about {duration_text(left)} to go at this run's rate (step {k} of {N})")
                if rows is not None and rows_every > 0 and k > 0 and k % rows_every == 0:
                    rows(self._series(st, st.rows), st.rows)
                physics(k)
                k += 1
            except Exception as e:  # a plugin (or the physics) failed: keep what is recorded
                if st.failed_at >= k:  # within whole steps: the step that failed, the one before done
                    k, k_done = st.failed_at, st.failed_at - 1
                st.status, st.reason = "failed", f"{type(e).__name__} at t = {k * cfg.control_dt_s:.4f} s: {e}"
                break
        wall = clock() - wall0
        if progress is not None:
            progress(k_done)
        series = self._series(st, st.rows)
        if rows is not None:
            rows(series, st.rows)
        if profile is not None:
            profile.update(spent)
        metrics = finish(st.acc, self.robot.n, cfg.t_eval_s, cfg.control_dt_s, self.task.in_contact)
        metrics.update(phases.figures(np.asarray(cfg.phases), st.arena_views(cs.TASK_STATE), cfg.control_dt_s))
        return Result(
            series, st.status, st.reason, k_done * cfg.control_dt_s, wall, st.warnings, metrics, fast, compile_s, whole
        )

    def _series(self, st: Stages, rows: int) -> dict[str, np.ndarray]:
        """The first ``rows`` recorded rows as named series (views), with the surface distance."""
        series = self.layout.series(st.rec[:rows])
        x = series["x_m"]
        surf = self.surface
        series["surface_distance_m"] = surf.distances(x) if surf is not None else np.full(rows, np.nan)
        return series


def _timed(f: Callable[[int], Any], spent: dict[str, float], name: str) -> Callable[[int], Any]:
    """f, adding the seconds it takes to spent[name] (the benchmark's breakdown)."""
    clock = time.perf_counter

    def timed(k: int) -> Any:
        t0 = clock()
        out = f(k)
        spent[name] += clock() - t0
        return out

    return timed


def _timed_whole(f: Callable[[int, int], int], spent: dict[str, float], name: str) -> Callable[[int, int], int]:
    """``Stages.advance`` (steps k .. end - 1), its seconds but those of Pinocchio's terms (timed
    apart, as "model terms") added to spent[name]."""
    clock = time.perf_counter

    def timed(k: int, end: int) -> int:
        terms_before = spent["model terms"]
        t0 = clock()
        out = f(k, end)
        spent[name] += clock() - t0 - (spent["model terms"] - terms_before)
        return out

    return timed
