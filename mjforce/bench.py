"""``mjforce bench``: the closed loop timed side by side with raw MuJoCo stepping.

In one process, one after the other, each case repeated and its median taken:

(a) raw MuJoCo: the scenario's model, pressed on the surface by a held torque,
    stepped for the same number of physics steps, setting the torque once per
    control period and doing nothing else;
(b) the full closed loop of paper-gpi and paper-levant at their rates
    (control 1 ms, physics 0.1 ms), without and with the Rerun recording;
(c) the same closed loops with the control period equal to the physics step.

For each: the median wall time, its ratio to (a), the real-time factor, the
peak memory the run allocated (tracemalloc; numpy's arrays included, MuJoCo's
and Pinocchio's own C buffers not), and a breakdown in microseconds per
control step (physics, sensors, estimator, controller, model terms inside
those two, recording).
"""

from __future__ import annotations

import json
import os
import platform
import statistics
import tempfile
import time
import tracemalloc
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import mujoco

from mjforce.build import build
from mjforce.dynamics import Dynamics
from mjforce.recording import Recorder, RecordingOptions
from mjforce.scenario import Scenario, load
from mjforce.simulation import Result, Simulation

SCHEMES = ("paper-gpi", "paper-levant")
MODEL_TERMS = (
    "mass_matrix",
    "coriolis_matrix",
    "gravity",
    "bias",
    "acceleration",
    "tip_position",
    "tip_jacobian",
    "tip_jdot_qdot",
)


@dataclass
class Case:
    name: str
    seconds: list[float] = field(default_factory=list)
    control_steps: int = 0
    sim_time_s: float = 0.0
    peak_memory_MB: float | None = None
    breakdown_us: dict[str, float] = field(default_factory=dict)

    @property
    def median_s(self) -> float:
        return statistics.median(self.seconds)


def _raw(scenario: str, overrides: list[str]) -> tuple[Callable[[], None], int, float]:
    """(run, control steps, simulated s) of raw MuJoCo stepping, pressed on the surface."""
    sim = build(load(scenario, overrides))
    m, cfg, dyn, surf = sim.robot.mj, sim.config, sim.robot.dynamics, sim.surface
    q0 = sim.q0
    Jphi = surf.constraint_jacobian(dyn.tip_position(q0), dyn.tip_jacobian(q0))
    tau = dyn.gravity(q0) - Jphi * 30.0  # press with 30 N, held the whole time
    d = mujoco.MjData(m)
    steps, sub = cfg.steps, cfg.substeps

    def run() -> None:
        mujoco.mj_resetData(m, d)
        d.qpos[:] = q0
        for _ in range(steps):
            d.ctrl[:] = tau
            mujoco.mj_step(m, d, sub)
        if d.ncon == 0:
            raise RuntimeError("the raw benchmark lost contact: it would not time the arm in contact")

    return run, steps, cfg.duration_s


class _TimedDynamics:
    """Wraps a Dynamics' methods to add up the time spent in them (model terms)."""

    def __init__(self, dyn: Dynamics) -> None:
        self.dyn, self.seconds = dyn, 0.0

    def __enter__(self) -> _TimedDynamics:
        for name in MODEL_TERMS:
            method = getattr(self.dyn, name)

            def timed(*args: Any, _m: Callable[..., Any] = method) -> Any:
                t0 = time.perf_counter()
                out = _m(*args)
                self.seconds += time.perf_counter() - t0
                return out

            setattr(self.dyn, name, timed)
        return self

    def __exit__(self, *exc: object) -> None:
        for name in MODEL_TERMS:
            delattr(self.dyn, name)


def _one_run(
    sc: Scenario, record: bool, sim: Simulation | None = None, profile: dict[str, float] | None = None
) -> tuple[Result, float, Simulation, float]:
    """(result, wall s including the recording, simulation, recording s) of one run of ``sim``
    (built fresh if not given)."""
    sim = build(sc) if sim is None else sim
    with tempfile.TemporaryDirectory() as tmp:
        recorder = (
            Recorder(RecordingOptions(path=Path(tmp) / "r.rrd"), [sc.name], sim.robot.n, "bench") if record else None
        )
        t0 = time.perf_counter()
        logger = recorder.run_logger(sc.name, sim.robot.dynamics, sim.surface, sim.task.path()) if recorder else None
        result = sim.run(rows=logger.send if logger else None, profile=profile)
        if recorder is not None:
            recorder.close()
        wall = time.perf_counter() - t0
    if result.status != "ok":
        raise RuntimeError(f"{sc.name}: the run {result.status}: {result.reason}")
    return result, wall, sim, recorder.seconds if recorder else 0.0


def _closed_loop(scenario: str, overrides: list[str], record: bool, repeats: int) -> Case:
    case = Case(f"{scenario}{' +rrd' if record else ''}")
    sc = load(scenario, overrides)
    for _ in range(repeats):
        result, wall, sim, _ = _one_run(sc, record)
        case.seconds.append(wall)
    case.control_steps, case.sim_time_s = sim.config.steps, result.t_end_s
    # the breakdown: one more run with the stage clocks on and the model terms wrapped
    prof: dict[str, float] = {}
    sim = build(sc)
    with _TimedDynamics(sim.robot.dynamics) as td:
        _, _, _, logging_s = _one_run(sc, record, sim, prof)
    steps = sim.config.steps
    case.breakdown_us = {k: 1e6 * v / steps for k, v in prof.items()}
    case.breakdown_us["model terms"] = 1e6 * td.seconds / steps
    case.breakdown_us["recording"] = 1e6 * logging_s / steps
    # peak memory: one more run under tracemalloc (which slows it, so it is not timed)
    tracemalloc.start()
    _one_run(sc, record)
    case.peak_memory_MB = tracemalloc.get_traced_memory()[1] / 1e6
    tracemalloc.stop()
    return case


def run_bench(quick: bool = False, repeats: int | None = None) -> dict[str, Any]:
    """Every case, side by side; returns the figures as a dict (what --json writes)."""
    duration = 0.5 if quick else 10.0
    repeats = repeats if repeats is not None else (1 if quick else 3)
    base = [f"simulation.duration_s={duration}"]
    fine = [*base, "simulation.control_dt_s=1e-4"]
    raw_run, raw_steps, raw_sim = _raw(SCHEMES[0], base)
    raw = Case("(a) raw MuJoCo", control_steps=raw_steps, sim_time_s=raw_sim)
    cases = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        raw_run()
        raw.seconds.append(time.perf_counter() - t0)
    for scheme in SCHEMES:
        for record in (False, True):
            c = _closed_loop(scheme, base, record, repeats)
            c.name = f"(b) {c.name}"
            cases.append(c)
    for scheme in SCHEMES:
        c = _closed_loop(scheme, fine, False, repeats)
        c.name = f"(c) {c.name}, control = physics step"
        cases.append(c)
    # raw stepping once more, after the others, so that drift in the machine's speed shows
    t0 = time.perf_counter()
    raw_run()
    raw.seconds.append(time.perf_counter() - t0)
    physics_steps = round(raw_sim / build(load(SCHEMES[0], base)).config.physics_dt_s)
    rows = []
    for c in [raw, *cases]:
        rows.append(
            {
                "case": c.name,
                "median_s": c.median_s,
                "repeats": len(c.seconds),
                "ratio_to_raw": c.median_s / raw.median_s,
                "realtime_factor": c.sim_time_s / c.median_s,
                "us_per_physics_step": 1e6 * c.median_s / physics_steps,
                "peak_memory_MB": c.peak_memory_MB,
                "breakdown_us_per_control_step": c.breakdown_us,
            }
        )
    targets = {
        "(b) without recording <= 2.0 x raw": all(
            r["ratio_to_raw"] <= 2.0 for r in rows if r["case"].startswith("(b)") and "+rrd" not in r["case"]
        ),
        "(b) with recording <= 2.2 x raw": all(r["ratio_to_raw"] <= 2.2 for r in rows if "+rrd" in r["case"]),
        "(c) <= 6 x raw": all(r["ratio_to_raw"] <= 6.0 for r in rows if r["case"].startswith("(c)")),
    }
    return {
        "quick": quick,
        "simulated_s": raw_sim,
        "physics_steps": physics_steps,
        "machine": (
            f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}, "
            f"MuJoCo {mujoco.__version__}"
        ),
        "cases": rows,
        "targets": targets,
    }


def format_table(report: dict[str, Any]) -> str:
    parts = ["physics", "sensors", "estimator", "controller", "model terms", "record", "recording"]
    head = (
        f"{'case':<44} {'median s':>9} {'x raw':>6} {'RTF':>6} {'us/phys':>8} {'peak MB':>8}"
        f"  breakdown us/control step ({', '.join(parts)})"
    )
    lines = [
        f"{report['simulated_s']:g} s simulated, {report['physics_steps']} physics steps; {report['machine']}",
        head,
    ]
    for r in report["cases"]:
        b = r["breakdown_us_per_control_step"]
        bd = " ".join(f"{b[p]:.1f}" if p in b else "-" for p in parts) if b else ""
        mem = f"{r['peak_memory_MB']:.1f}" if r["peak_memory_MB"] is not None else "-"
        lines.append(
            f"{r['case']:<44} {r['median_s']:9.3f} {r['ratio_to_raw']:6.2f} {r['realtime_factor']:6.2f} "
            f"{r['us_per_physics_step']:8.2f} {mem:>8}  {bd}"
        )
    lines.append("targets: " + "; ".join(f"{k}: {'met' if v else 'NOT met'}" for k, v in report["targets"].items()))
    return "\n".join(lines)


def write_json(report: dict[str, Any], path: Path) -> None:
    path.write_text(json.dumps(report, indent=2) + "\n")
