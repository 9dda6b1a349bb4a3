"""Running a scenario into an output folder: metrics.json, the time series and the figures.

Layout of a run folder:

    metrics.json       figures of merit and how the run ended (written first; its "outputs"
                       says "complete" once the rest is written, or which file failed)
    timeseries.npz     one array per signal (names carry their SI units)
    timeseries.csv     the same, one column per component
    scenario.json      every scenario key as it was used, defaults filled in
    figures/*.png      the paper's Figs. 2-11 for this run, plus force tracking

Every file is written to a temporary name and renamed, so a file that exists
is complete; a write that fails is an OutputError naming the file and the space.
"""

from __future__ import annotations

import csv
import json
import os
import platform
import shutil
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from mjforce import __version__
from mjforce.engine.metrics import meets_targets
from mjforce.engine.mujoco_warnings import MuJoCoWarning
from mjforce.engine.simulation import Result, Simulation
from mjforce.errors import InputError, OutputError
from mjforce.scenario.build import build, model_error_of, surface_error_of
from mjforce.scenario.scenario import Scenario
from mjforce.world import model_error
from mjforce.world.surface import Surface

if TYPE_CHECKING:
    from mjforce.outputs.recording import Recorder

# matplotlib and Rerun are imported where figures are drawn: a sweep's points draw none, and
# their workers start faster without them


def prepare_folder(out: Path, force: bool) -> None:
    """Refuse an existing folder (unless force) and check it can be written, before a run."""
    if out.exists() and not force and not (out.is_dir() and not any(out.iterdir())):  # an empty one is fine
        raise InputError(
            f"{out}: output folder already exists (--force on the command line, force=True from Python, writes into it)"
        )
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / ".mjforce-write-test"
        probe.write_text("")
        probe.unlink()
    except OSError as e:
        raise InputError(f"{out}: output folder cannot be written: {e.strerror or e}") from None


def _atomic(path: Path, write: Callable[[Path], None], size_hint: int | None = None) -> None:
    """Write through a temporary file renamed into place: a file is whole or absent. A failure
    removes the temporary file and is an OutputError naming the file, and the space it needed
    (size_hint bytes, where known) against the space left."""
    tmp = path.with_name(f".{path.name}.tmp")
    try:
        write(tmp)
        os.replace(tmp, path)
    except OSError as e:
        tmp.unlink(missing_ok=True)
        try:
            free = f"{shutil.disk_usage(path.parent).free / 1e6:.1f} MB free"
        except OSError:
            free = "free space unknown"
        need = f"needs about {size_hint / 1e6:.1f} MB, " if size_hint else ""
        raise OutputError(f"{path}: could not be written ({e.strerror or e}; {need}{free})") from None


def write_series(series: dict[str, np.ndarray], out: Path, csv_too: bool = True) -> None:
    def npz(p: Path) -> None:
        with open(p, "wb") as f:
            np.savez(f, **series)

    _atomic(out / "timeseries.npz", npz, sum(a.nbytes for a in series.values()))

    columns: list[tuple[str, np.ndarray]] = []
    for name, a in series.items():
        if a.ndim == 1:
            columns.append((name, a))
            continue
        # one column per component: name[i], or name[i][j] for a series of matrices (the joints)
        for index in np.ndindex(*a.shape[1:]):
            columns.append((name + "".join(f"[{i}]" for i in index), a[(slice(None), *index)]))

    def write_csv(p: Path) -> None:
        with open(p, "w", newline="") as f:
            w = csv.writer(f)
            w.writerow([c for c, _ in columns])
            w.writerows(
                zip(
                    *(col.astype(float) if col.dtype == bool else col for _, col in columns),
                    strict=True,
                )
            )

    if csv_too:
        _atomic(out / "timeseries.csv", write_csv)
    else:
        (out / "timeseries.csv").unlink(missing_ok=True)  # no stale one from an earlier --force run


def write_json(obj: Any, path: Path) -> None:
    def dump(p: Path) -> None:
        p.write_text(json.dumps(obj, indent=2, default=str) + "\n")

    _atomic(path, dump)


@dataclass
class RunOutcome:
    scenario: Scenario
    result: Result
    metrics: dict[str, Any]
    folder: Path
    surface: Surface | None = None


def run_metrics(sc: Scenario, sim: Simulation, result: Result, logging_s: float | None = None) -> dict[str, Any]:
    """metrics.json's dict for a finished run: how it ended, its figures of merit from every
    control step, its verdict against the targets, and what it ran on."""
    cfg = sim.config
    sim_time = result.t_end_s
    metrics = {
        "status": result.status,
        "reason": result.reason or None,
        "stopped_at_s": result.t_end_s if result.status != "ok" else None,
        "warnings": [*sc.warnings, *result.warnings],
        "scenario": sc.name,
        "estimator": sc["estimator.name"],
        "observer": sc["observer.name"],
        "controller": sc["controller.name"],
        "seed": sc["seed"],
        "duration_s": cfg.duration_s,
        "t_end_s": sim_time,
        "physics_dt_s": cfg.physics_dt_s,
        "control_dt_s": cfg.control_dt_s,
        **result.metrics,  # from every control step, recorded or not
        "loop": "fast" if result.fast_path else "python",
        "whole_steps": result.whole_steps,  # one compiled call a step, through MuJoCo's C API
        "force_measured": sc["controller.force_source"] == "sensor",
        "wall_time_s": result.wall_time_s,
        "compile_s": result.compile_s,  # numba compiling or loading the kernels, before the run's clock
        "logging_s": logging_s,
        "realtime_factor": sim_time / result.wall_time_s if result.wall_time_s > 0 else None,
        "mjforce_version": __version__,
        "machine": f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}",
        "finished_at": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
    }
    lost = metrics.get("contact_lost_s")
    # a flag of its own beside the status (which contact_loss_fails alone decides): the summary line,
    # comparison.md, results.csv and the study maps all show it
    metrics["contact_lost"] = None if lost is None else bool(lost > cfg.contact_loss_limit_s)
    # what the model-based plugins' model got wrong ({}: the exact model; mjforce.world.model_error)
    metrics["model_error"] = model_error.describe(model_error_of(sc))
    metrics["surface_error"] = surface_error_of(sc).describe()  # {}: the plan's surface is MuJoCo's
    # the verdict beside the numbers (None for a free-motion task: nothing to meet)
    metrics["targets"] = {
        k: sc[f"targets.{k}"] for k in ("rms_force_error_N", "rms_position_error_m", "contact_lost_s")
    }
    metrics["meets_targets"] = meets_targets(metrics) if sim.task.in_contact else None
    if metrics["force_measured"]:
        metrics["rms_force_estimate_error_N"] = None  # null when the force is measured
        metrics["max_force_estimate_error_N"] = None
        metrics["mean_force_estimate_error_N"] = None
    return metrics


def run_scenario(
    sc: Scenario,
    out: Path,
    force: bool = False,
    progress: Callable[[int, int], None] | None = None,
    stop: Callable[[], bool] | None = None,
    recorder: Recorder | None = None,
    sim: Simulation | None = None,
    series: bool = True,
    say: Callable[[str], None] | None = None,
) -> RunOutcome:
    """Check, run and write one scenario (and its part of a Rerun recording).

    InputError before anything is written; ``sim`` may be given already built; ``series``
    False writes no time series (a study's points keep only their metrics by default); ``say``
    is told of a slow compile and a long run's time to go (``Simulation.run``).
    """
    sim = build(sc) if sim is None else sim
    prepare_folder(out, force)
    steps = sim.config.steps
    logger, every = None, 0
    logged_before = recorder.seconds if recorder is not None else 0.0
    if recorder is not None:
        logger = recorder.run_logger(sc.name, sim.robot.dynamics, sim.surface, sim.task.path())
        if recorder.options.live:
            every = max(1, round(recorder.options.chunk_s / sim.config.control_dt_s))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", MuJoCoWarning)
        result = sim.run(
            progress=(lambda k: progress(k, steps)) if progress else None,
            stop=stop,
            rows=logger.send if logger is not None else None,
            rows_every=every,
            say=say,
        )
    for w in caught:  # MuJoCo's warnings belong to the run's record; others are shown as usual
        if issubclass(w.category, MuJoCoWarning):
            if str(w.message) not in result.warnings:
                result.warnings.append(str(w.message))
        else:
            warnings.showwarning(w.message, w.category, w.filename, w.lineno)
    if recorder is not None:
        problem = recorder.flush()  # the file holds this run before anything else is written
        if problem:
            result.warnings.append(problem)
    metrics = run_metrics(sc, sim, result, recorder.seconds - logged_before if recorder is not None else None)
    # smallest and most valuable first: the metrics, then what the run was, then the rest; the
    # metrics say whether the rest was written (a full disk loses the figures, not the numbers)
    metrics["outputs"] = "being written"
    write_json(metrics, out / "metrics.json")
    write_json({"name": sc.name, "source": str(sc.source), **sc.values}, out / "scenario.json")
    try:
        if series:
            write_series(result.series, out, csv_too=sc["outputs.csv"])
        if sc["outputs.figures"]:
            from mjforce.outputs.figures import run_figures

            try:
                run_figures(result.series, sc.name, sim.surface, out / "figures")
            except OSError as e:  # matplotlib's own writes
                raise OutputError(f"{out / 'figures'}: could not be written ({e.strerror or e})") from None
    except OutputError as e:
        metrics["outputs"] = f"incomplete: {e}"
        try:
            write_json(metrics, out / "metrics.json")
        except OutputError:
            pass  # the first metrics.json stands, saying "being written"
        raise
    metrics["outputs"] = "complete"
    write_json(metrics, out / "metrics.json")
    return RunOutcome(sc, result, metrics, out, sim.surface)


#: the metrics that time the run (the machine's, not the simulation's: they differ run to run);
#: a study's metrics.json adds point_wall_s
TIMINGS = ("wall_time_s", "compile_s", "logging_s", "realtime_factor")

#: the rows of the comparison table: (metrics key, label, scale, format)
TABLE_ROWS = [
    ("status", "status", None, "{}"),
    ("meets_targets", "meets_targets", None, "{}"),  # the name scripts read, as in metrics.json
    ("contact_lost", "contact lost", None, "{}"),
    ("rms_position_error_m", "RMS position error [mm]", 1e3, "{:.3f}"),
    ("max_position_error_m", "max position error [mm]", 1e3, "{:.3f}"),
    ("rms_tangential_position_error_m", "RMS position error along the surface [mm]", 1e3, "{:.3f}"),
    ("rms_force_error_N", "RMS force error [N]", 1.0, "{:.3f}"),
    ("max_force_error_N", "max force error [N]", 1.0, "{:.3f}"),
    ("force_error_peak_to_peak_N", "force error peak-to-peak [N]", 1.0, "{:.3f}"),
    ("rms_velocity_error_rad_s", "RMS velocity estimate error [rad/s]", 1.0, "{:.2e}"),
    ("max_velocity_error_rad_s", "max velocity estimate error [rad/s]", 1.0, "{:.2e}"),
    ("rms_force_estimate_error_N", "RMS force estimate error [N]", 1.0, "{:.3f}"),
    ("rms_normal_estimate_error_deg", "RMS normal estimate error [deg]", 1.0, "{:.3f}"),
    ("rms_observer_force_error_N", "RMS observer's force error [N]", 1.0, "{:.3f}"),
    ("rms_observer_normal_error_deg", "RMS observer's normal error [deg]", 1.0, "{:.3f}"),
    ("contact_lost_s", "time out of contact after 0.1 s [s]", 1.0, "{:.3f}"),
    ("max_penetration_m", "max penetration [mm]", 1e3, "{:.5f}"),
    ("realtime_factor", "real-time factor", 1.0, "{:.2f}"),
]


#: rows shown only when a run has an observer
OBSERVER_ROWS = ("rms_observer_force_error_N", "rms_observer_normal_error_deg")


def _cell(metrics: dict[str, Any], key: str, scale: float | None, fmt: str) -> str:
    v = metrics.get(key)
    if v is None:
        return "n/a"
    if isinstance(v, bool):
        return "yes" if v else "no"
    return fmt.format(v * scale if scale is not None else v)


def comparison_table(outcomes: dict[str, dict[str, Any]], t_eval_s: float) -> tuple[str, list[list[str]]]:
    """(markdown, csv rows) of the metrics side by side."""
    names = list(outcomes)
    rows = [["metric", *names]]
    for key, label, scale, fmt in TABLE_ROWS:
        if key in OBSERVER_ROWS and all(outcomes[n].get(key) is None for n in names):
            continue  # no run had an observer: no rows for it
        rows.append([label, *(_cell(outcomes[n], key, scale, fmt) for n in names)])
    md = [f"Average performance over [{t_eval_s:g} s, end] (MuJoCo ground truth)", ""]
    md.append("| " + " | ".join(rows[0]) + " |")
    md.append("|" + "---|" * len(rows[0]))
    md.extend("| " + " | ".join(r) + " |" for r in rows[1:])
    return "\n".join(md) + "\n", rows


def write_comparison(outcomes: dict[str, RunOutcome | dict[str, Any]], out: Path, t_eval_s: float) -> str:
    metrics = {n: (o.metrics if isinstance(o, RunOutcome) else o) for n, o in outcomes.items()}
    md, rows = comparison_table(metrics, t_eval_s)
    _atomic(out / "comparison.md", lambda p: p.write_text(md))

    def write_csv(p: Path) -> None:
        with open(p, "w", newline="") as f:
            csv.writer(f).writerows(rows)

    _atomic(out / "comparison.csv", write_csv)
    runs = {n: o.result.series for n, o in outcomes.items() if isinstance(o, RunOutcome)}
    if runs:
        first = next(o for o in outcomes.values() if isinstance(o, RunOutcome))
        from mjforce.outputs.figures import comparison_figures

        comparison_figures(runs, first.surface, out / "figures")
    return md
