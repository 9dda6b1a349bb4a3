"""``mjforce bench``: the closed loop timed side by side with raw MuJoCo stepping.

In one process, the repetitions interleaved (a, b, c, a, b, c, ...) so that the
machine's noise falls on every case alike, and the median of each case taken:

(a) raw MuJoCo: the scenario's model, pressed on the surface by a held torque,
    stepped for the same number of physics steps, setting the torque once per
    control period and doing nothing else;
(b) the full closed loops of the GPI and Levant schemes at 1 kHz control and
    10 kHz physics (paper-gpi-1khz, paper-levant-1khz), without and with the
    Rerun recording, on the compiled fast path; and the Levant one on the
    Python path, for comparison;
(c) the paper-rate built-ins paper-gpi and paper-levant, control = physics =
    0.1 ms, on the fast path;
(d) the UR5 on the sphere (ur5-sphere-gpi, ur5-sphere-levant, control = physics
    = 0.1 ms, and the GPI one at 1 kHz control), with their ratios to raw
    MuJoCo stepping of the same UR5 scene, (a) for the UR5.

``--estimators`` and ``--controllers`` add (b) and (c) cases of the Levant scheme with each
estimator or control law in place of its own, and, for a control law, a (d) case on the UR5
(ur5-sphere-levant with it): each against the hybrid law's case beside it, by three ratios: of
the medians, of the fastest repeats, and the median of each round's ratio (the steadiest where
the machine's speed drifts between rounds). With ``--controllers`` each law's compiled step and
the hybrid law's are also timed alone (``kernel_ns``), on the planar arm and on the UR5: what the
law's own arithmetic costs a control step, beside the Pinocchio terms each case's breakdown shows.

Before any timing, one short run of each scheme compiles its kernels (or loads
them from numba's cache): that time is reported apart, as ``compile_s``. For
each case: the median wall time, its ratio to (a), the real-time factor, the
peak memory the run allocated (tracemalloc; numpy's arrays included, MuJoCo's
and Pinocchio's own C buffers not), whether it ran the fast path, and a
breakdown in microseconds per control step (each stage of ``mjforce.engine.stages``,
and the recording).
"""

from __future__ import annotations

import json
import math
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
import numba
import numpy as np

from mjforce.compiled import arena
from mjforce.compiled import signals as S
from mjforce.engine.simulation import STAGES, Result, Simulation
from mjforce.outputs.recording import Recorder, RecordingOptions
from mjforce.scenario.build import build
from mjforce.scenario.scenario import Scenario, load
from mjforce.world import tip_terms

SCHEMES = ("paper-gpi", "paper-levant")
#: the floor: MuJoCo's own C loop (scripts look for "C loop")
C_LOOP = "(a) MuJoCo's C loop"
UR5 = ("ur5-sphere-gpi", "ur5-sphere-levant")


@dataclass
class Case:
    name: str
    raw: str = "(a) raw MuJoCo"  #: the raw case its ratio is to
    seconds: list[float] = field(default_factory=list)
    control_steps: int = 0
    sim_time_s: float = 0.0
    peak_memory_MB: float | None = None
    breakdown_us: dict[str, float] = field(default_factory=dict)
    fast_path: bool | None = None
    whole_steps: bool | None = None  #: one compiled call a step, through MuJoCo's C API

    base: str = ""  #: for an estimator's or a law's case, the scheme's own case it is set beside

    @property
    def median_s(self) -> float:
        return statistics.median(self.seconds)


def _raw(scenario: str, overrides: list[str], c_loop: bool = False) -> tuple[Callable[[], None], int, float]:
    """(run, control steps, simulated s) of raw MuJoCo stepping, pressed on the surface: the
    torque set every control period, or (``c_loop``) once, and every physics step in one call of
    MuJoCo's own C loop (``mj_step`` with nstep), the floor of any loop that controls."""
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
        if c_loop:
            d.ctrl[:] = tau
            mujoco.mj_step(m, d, steps * sub)
        else:
            for _ in range(steps):
                d.ctrl[:] = tau
                mujoco.mj_step(m, d, sub)
        if d.ncon == 0:
            raise RuntimeError("the raw benchmark lost contact: it would not time the arm in contact")

    return run, steps, cfg.duration_s


def _one_run(
    sc: Scenario, record: bool, profile: dict[str, float] | None = None
) -> tuple[Result, float, Simulation, float]:
    """(result, wall s including the recording, simulation, recording s) of one fresh run."""
    sim = build(sc)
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


def _closed_loop(name: str, scenario: str, overrides: list[str], record: bool) -> tuple[Case, Callable[[], None]]:
    """The case and one timed repetition of it (appended to case.seconds)."""
    case = Case(name)
    sc = load(scenario, overrides)

    def once() -> None:
        result, wall, sim, _ = _one_run(sc, record)
        case.seconds.append(wall)
        case.control_steps, case.sim_time_s, case.fast_path = sim.config.steps, result.t_end_s, result.fast_path
        case.whole_steps = result.whole_steps

    return case, once


def _details(case: Case, scenario: str, overrides: list[str], record: bool) -> None:
    """The breakdown (one more run with the stage clocks on) and the peak memory (one more,
    under tracemalloc, which slows it, so neither is timed)."""
    sc = load(scenario, overrides)
    prof: dict[str, float] = {}
    _, _, sim, logging_s = _one_run(sc, record, profile=prof)
    steps = sim.config.steps
    case.breakdown_us = {k: 1e6 * v / steps for k, v in prof.items()}
    case.breakdown_us["recording"] = 1e6 * logging_s / steps
    tracemalloc.start()
    _one_run(sc, record)
    case.peak_memory_MB = tracemalloc.get_traced_memory()[1] / 1e6
    tracemalloc.stop()


#: ``--estimators``' names beyond the installed estimators: a composed scheme
COMPOSED = {"levant-implicit+momentum": ['estimator.name="levant-implicit"', "estimator.params={}",
                                         'observer.name="momentum"', "sensors.force_sensor=false",
                                         'controller.force_source="observer"']}  # fmt: skip


def estimator_overrides(name: str) -> list[str]:
    """The Levant scheme with this estimator (or composed scheme) in place of Levant's."""
    return COMPOSED.get(name, [f'estimator.name="{name}"', "estimator.params={}"])


@numba.njit(nogil=True)  # not cached: compiled for each kernel it is handed
def _kernel_loop(step: Callable[..., None], table: np.ndarray, count: int) -> None:
    bus, L, params, state = arena.f64(table, 0), arena.i64(table, 1), arena.f64(table, 2), arena.f64(table, 3)
    for _ in range(count):
        step(bus, L, params, state)


def kernel_ns(scenario: str, overrides: list[str], count: int, repeats: int) -> float:
    """The scenario's control law's compiled step alone, ns a call (the fastest of the repeats): a
    compiled loop of ``count`` calls on its step vector at the plan's start, with the model terms
    there (as the loop computes them before the law: Pinocchio's H, J, g and tip, the joints'
    placements), the plan's reference, the desired force and a unit normal. What the law's own
    arithmetic costs, without the machine's noise in the whole loop's."""
    sim = build(load(scenario, overrides))
    kern, lay, dyn, d = sim.controller.kernel(), sim.layout, sim.robot.dynamics, sim.dim
    q = sim.q0
    bus = lay.new()
    for sig, value in ((S.Q_MEAS, q), (S.QD, q), (S.XD, dyn.tip_position(q)[:d]), (S.H, dyn.mass_matrix(q).ravel()),
                       (S.J, dyn.tip_jacobian(q)[:d].ravel()), (S.G, dyn.gravity(q)),
                       (S.TIP, dyn.tip_position(q)[:d]), (S.KIN, tip_terms.kinematics(dyn, q)),
                       (S.NORMAL_USED, np.eye(d)[-1])):  # fmt: skip
        lay.view(bus, sig)[:] = value
    bus[lay.offsets[S.F_USED]] = bus[lay.offsets[S.F_D]] = bus[lay.offsets[S.F]] = 20.0
    L = np.ascontiguousarray(lay.offsets, dtype=np.int64)
    params, state = np.ascontiguousarray(kern.params), np.ascontiguousarray(kern.state)
    table = arena.table([bus, L, params, state])
    _kernel_loop(kern.step, table, 10)  # compiles the loop for this kernel
    best = math.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        _kernel_loop(kern.step, table, count)
        best = min(best, time.perf_counter() - t0)
    return 1e9 * best / count


def controller_overrides(name: str) -> list[str]:
    """The Levant scheme with this control law in place of the hybrid law (its default gains)."""
    return [f'controller.name="{name}"', "controller.params={}"]


def run_bench(
    quick: bool = False, repeats: int | None = None, estimators: tuple[str, ...] = (), controllers: tuple[str, ...] = ()
) -> dict[str, Any]:
    """Every case, side by side; returns the figures as a dict (what --json writes). Each name
    in ``estimators`` adds (b) and (c) cases of the Levant scheme with that estimator, each in
    ``controllers`` the same with that control law and a (d) case of it on the UR5 (its kernel
    against the hybrid law's)."""
    duration = 0.5 if quick else 10.0
    repeats = repeats if repeats is not None else (1 if quick else 3)
    base = [f"simulation.duration_s={duration}"]
    compile_s = {}
    variants = [(f"paper-levant{rate} with {e}", f"paper-levant{rate}", estimator_overrides(e))
                for e in estimators for rate in ("-1khz", "")]  # fmt: skip
    variants += [(f"paper-levant{rate} with {c}", f"paper-levant{rate}", controller_overrides(c))
                 for c in controllers for rate in ("-1khz", "")]  # fmt: skip
    # each law on the UR5 too (n = 6, d = 3: its null space, H's size), against ur5-sphere-levant
    on_ur5 = [(f"{UR5[1]} with {c}", UR5[1], controller_overrides(c)) for c in controllers]
    first = [(scheme, scheme, []) for scheme in (*SCHEMES, *UR5)]
    for key, scheme, extra in (*first, *variants, *on_ur5):  # compile (or load from the cache) before anything is timed
        t0 = time.perf_counter()
        _one_run(load(scheme, ["simulation.duration_s=0.01", *extra]), False)
        compile_s[key] = time.perf_counter() - t0
    raw_run, raw_steps, raw_sim = _raw(f"{SCHEMES[0]}-1khz", base)
    raw = Case("(a) raw MuJoCo", control_steps=raw_steps, sim_time_s=raw_sim)
    ur5_run, ur5_steps, _ = _raw(UR5[0], base)
    raw_ur5 = Case("(a) raw MuJoCo, UR5 scene", control_steps=ur5_steps, sim_time_s=raw_sim)
    c_run, _, _ = _raw(f"{SCHEMES[0]}-1khz", base, c_loop=True)
    c_loop = Case(C_LOOP, control_steps=raw_steps, sim_time_s=raw_sim)
    ur5_c_run, _, _ = _raw(UR5[0], base, c_loop=True)
    c_loop_ur5 = Case(f"{C_LOOP}, UR5 scene", raw_ur5.name, control_steps=ur5_steps, sim_time_s=raw_sim)
    raws = {raw.name: (raw, raw_run), raw_ur5.name: (raw_ur5, ur5_run), c_loop.name: (c_loop, c_run),
            c_loop_ur5.name: (c_loop_ur5, ur5_c_run)}  # fmt: skip

    def raw_once() -> None:
        for case, run in raws.values():
            t0 = time.perf_counter()
            run()
            case.seconds.append(time.perf_counter() - t0)

    plan: list[tuple[Case, Callable[[], None], str, list[str], bool]] = []
    for scheme in SCHEMES:
        for record in (False, True):
            name = f"(b) {scheme}-1khz{' +rrd' if record else ''}"
            plan.append((*_closed_loop(name, f"{scheme}-1khz", base, record), f"{scheme}-1khz", base, record))
    python = [*base, 'simulation.loop="python"']
    plan.append((*_closed_loop("(b) paper-levant-1khz, Python path", "paper-levant-1khz", python, False),
                 "paper-levant-1khz", python, False))  # fmt: skip
    for scheme in SCHEMES:
        name = f"(c) {scheme}, control = physics step"
        plan.append((*_closed_loop(name, scheme, base, False), scheme, base, False))
    for key, scheme, extra in variants:
        name = f"({'b' if scheme.endswith('1khz') else 'c'}) {key}"
        case, once = _closed_loop(name, scheme, [*base, *extra], False)
        case.base = f"(b) {scheme}" if scheme.endswith("1khz") else f"(c) {scheme}, control = physics step"
        plan.append((case, once, scheme, [*base, *extra], False))
    ur5_1khz = [*base, "simulation.control_dt_s=1e-3", "simulation.record_every=1"]
    ur5_own = f"(d) {UR5[1]}, control = physics step"
    for scenario, overrides, name, beside in (
        (UR5[0], base, f"(d) {UR5[0]}, control = physics step", ""),
        (UR5[1], base, ur5_own, ""),
        (UR5[0], ur5_1khz, f"(d) {UR5[0]} at 1 kHz control", ""),
        *((UR5[1], [*base, *extra], f"(d) {key}", ur5_own) for key, _, extra in on_ur5),
    ):
        case, once = _closed_loop(name, scenario, overrides, False)
        case.raw, case.base = raw_ur5.name, beside
        plan.append((case, once, scenario, overrides, False))
    for _ in range(repeats):  # interleaved: a, b, c, a, b, c, ...
        raw_once()
        for _, once, *_ in plan:
            once()
    raw_once()  # once more after the others, so that drift in the machine's speed shows
    for case, _, scenario, overrides, record in plan:
        _details(case, scenario, overrides, record)
    cases = [c for c, *_ in plan]
    kernels = []  # each law's step alone beside the hybrid law's, on the planar arm and the UR5
    for scenario in ("paper-levant", UR5[1]) if controllers else ():
        for c in ("hybrid", *controllers):
            extra = controller_overrides(c) if c != "hybrid" else []
            ns = kernel_ns(scenario, [*base, *extra], 2000 if quick else 20_000, max(7, repeats))
            kernels.append({"scenario": scenario, "controller": c, "ns_per_step": ns})
            kernels[-1]["ratio_to_hybrid"] = ns / next(k["ns_per_step"] for k in kernels if k["scenario"] == scenario)
    physics_steps = round(raw_sim / build(load(SCHEMES[0], base)).config.physics_dt_s)
    rows = []
    floor = {raw.name: c_loop, raw_ur5.name: c_loop_ur5, c_loop.name: c_loop, c_loop_ur5.name: c_loop_ur5}
    by_name = {c.name: c for c in cases}
    for c in [c_loop, c_loop_ur5, raw, raw_ur5, *cases]:
        ref = c if c is raw or c is raw_ur5 else raws[c.raw][0]
        c_ref = floor[c.name] if c.name in floor else floor[c.raw]
        rows.append(
            {
                "case": c.name,
                "raw_case": ref.name,
                "median_s": c.median_s,
                "repeats": len(c.seconds),
                "seconds": c.seconds,  # every repetition, in the order they ran
                "ratio_to_raw": c.median_s / ref.median_s,
                "c_loop_case": c_ref.name,
                "ratio_to_c_loop": c.median_s / c_ref.median_s,
                "realtime_factor": c.sim_time_s / c.median_s,
                "us_per_physics_step": 1e6 * c.median_s / physics_steps,
                "peak_memory_MB": c.peak_memory_MB,
                "fast_path": c.fast_path,
                "whole_steps": c.whole_steps,
                "breakdown_us_per_control_step": c.breakdown_us,
            }
        )
        if c.base:  # beside its scheme's own case: the medians' ratio, the fastest repeats' (a shared
            # machine's noise only ever adds time) and the median of each round's ratio (a round runs
            # both, seconds apart: slow spells of the machine hit both)
            own = by_name[c.base]
            paired = statistics.median(a / b for a, b in zip(c.seconds, own.seconds, strict=True))
            rows[-1].update(base_case=own.name, ratio_to_base=c.median_s / own.median_s,
                            fastest_ratio_to_base=min(c.seconds) / min(own.seconds),
                            paired_ratio_to_base=paired)  # fmt: skip
    ratio = {r["case"]: r["ratio_to_raw"] for r in rows}
    b_plain, b_rrd = ([ratio[f"(b) {s}-1khz{rrd}"] for s in SCHEMES] for rrd in ("", " +rrd"))
    at_physics = [ratio[f"(c) {s}, control = physics step"] for s in SCHEMES]
    ur5 = [ratio[f"(d) {s}, control = physics step"] for s in UR5]
    targets = {  # issue 23's, for the two schemes (the estimators' extra cases are not held to them)
        "(b) 1 kHz control <= 1.1 x raw": max(b_plain) <= 1.1,
        "(b) with the recording <= 1.2 x raw": max(b_rrd) <= 1.2,
        "(c) control = physics <= 2.5 x raw": max(at_physics) <= 2.5,
        "(d) the UR5 at control = physics <= 2.2 x raw": max(ur5) <= 2.2,
    }
    return {
        "quick": quick,
        "simulated_s": raw_sim,
        "physics_steps": physics_steps,
        "machine": (
            f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}, "
            f"MuJoCo {mujoco.__version__}"
        ),
        "compile_s": compile_s,
        "cases": rows,
        "kernels": kernels,
        "targets": targets,
    }


def format_table(report: dict[str, Any]) -> str:
    parts = [*STAGES, "physics", "recording"]
    head = (
        f"{'case':<44} {'median s':>9} {'x raw':>6} {'x C':>6} {'RTF':>6} {'us/phys':>8} {'peak MB':>8} {'fast':>5}"
        f"  breakdown us/control step ({', '.join(parts)})"
    )
    compiled = ", ".join(f"{k} {v:.2f} s" for k, v in report["compile_s"].items())
    lines = [
        f"{report['simulated_s']:g} s simulated, {report['physics_steps']} physics steps; {report['machine']}",
        f"first run of each scheme (numba compiles its kernels, or loads them from the cache): {compiled}",
        head,
    ]
    for r in report["cases"]:
        b = r["breakdown_us_per_control_step"]
        bd = " ".join(f"{b[p]:.1f}" if p in b else "-" for p in parts) if b else ""
        mem = f"{r['peak_memory_MB']:.1f}" if r["peak_memory_MB"] is not None else "-"
        fast = {None: "-", True: "yes", False: "no"}[r["fast_path"]] if not r["whole_steps"] else "whole"
        lines.append(
            f"{r['case']:<44} {r['median_s']:9.3f} {r['ratio_to_raw']:6.2f} {r['ratio_to_c_loop']:6.2f} "
            f"{r['realtime_factor']:6.2f} "
            f"{r['us_per_physics_step']:8.2f} {mem:>8} {fast:>5}  {bd}"
        )
    beside = [r for r in report["cases"] if "base_case" in r]
    if beside:
        lines.append(
            "beside the scheme's own case (an estimator's or a law's cost): median / fastest repeat / "
            "median of the rounds' ratios"
        )
        lines += [f"  {r['case']:<42} x {r['ratio_to_base']:.3f} / {r['fastest_ratio_to_base']:.3f} / "
                  f"{r['paired_ratio_to_base']:.3f}  ({r['base_case']})" for r in beside]  # fmt: skip
    if report.get("kernels"):
        lines.append(
            "each control law's compiled step alone, ns a call (fastest repeat; its Pinocchio terms are the "
            "cases' 'model terms'):"
        )
        for scenario in dict.fromkeys(k["scenario"] for k in report["kernels"]):
            lines.append(
                f"  {scenario}: "
                + ", ".join(
                    f"{k['controller']} {k['ns_per_step']:.0f}" for k in report["kernels"] if k["scenario"] == scenario
                )
            )
    lines.append("targets: " + "; ".join(f"{k}: {'met' if v else 'NOT met'}" for k, v in report["targets"].items()))
    return "\n".join(lines)


def write_json(report: dict[str, Any], path: Path) -> None:
    path.write_text(json.dumps(report, indent=2) + "\n")
