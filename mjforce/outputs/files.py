"""Running a scenario into an output folder: metrics.json, the time series and the figures.

Layout of a run folder:

    metrics.json         figures of merit and how the run ended (written first; its "outputs"
                         says "complete" once the rest is written, or which file failed)
    timeseries.parquet   the recorded rows, one column per component (names carry their SI
                         units: q_rad[0], force_N, ...), zstd-compressed; ``read_series`` gives
                         the arrays back, pandas (``read_parquet``) and polars read it as a table
    timeseries.csv       the same columns as text, only with ``outputs.csv = true``
    scenario.json        every scenario key as it was used, defaults filled in
    figures/*.png        the paper's Figs. 2-11 for this run, plus force tracking
    recording.rrd        the Rerun recording (written by the caller: ``mjforce.api.run``)

Every file is written to a temporary name and renamed, so a file that exists
is complete; a write that fails is an OutputError naming the file and the space.
A folder written into again (``--force``) first loses what an earlier mjforce command wrote
there (its manifest, ``MANIFEST``, says what), so nothing of it can be read beside the new run's
files; what else the folder holds stays.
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
from mjforce.world.task import ContactTask

if TYPE_CHECKING:
    from mjforce.outputs.recording import Recorder

# matplotlib and Rerun are imported where figures are drawn: a sweep's points draw none, and
# their workers start faster without them

SERIES_FILE = "timeseries.parquet"
#: each output folder's record of what mjforce found there and what it wrote (``note_written``)
MANIFEST = ".mjforce-folder.json"
#: what versions before the manifest wrote into a run's, compare's, study's or tuning's folder:
#: removed from such a folder (one with a metrics.json, comparison.md or study.toml) on --force
LEGACY_OUTPUTS = (
    "metrics.json", "scenario.json", "timeseries.npz", "timeseries.csv", "recording.rrd", "recording.rrd.incomplete",
    "comparison.md", "comparison.csv", "study.toml", "results.csv", "theory.csv", "seeds.csv", "study.db",
    "trials.csv", "best.toml", "validate.csv",
)  # fmt: skip


def _entries(out: Path) -> set[str]:
    """Every file and folder below ``out``, as relative POSIX paths (the manifest aside)."""
    found: set[str] = set()
    for root, dirs, files in os.walk(out):
        rel = Path(root).relative_to(out)
        for name in [*dirs, *files]:
            found.add((rel / name).as_posix())
    found.discard(MANIFEST)
    return found


def _manifest(out: Path) -> dict[str, Any] | None:
    try:
        m = json.loads((out / MANIFEST).read_text())
    except (OSError, ValueError):
        return None
    return m if isinstance(m, dict) and isinstance(m.get("kept"), list) else None


def _write_manifest(out: Path, m: dict[str, Any]) -> None:
    (out / MANIFEST).write_text(json.dumps(m, indent=0) + "\n")


def note_written(out: Path) -> None:
    """At the end of a command that wrote into ``out`` (made ready by ``prepare_folder``): record
    what it wrote there, the folder's entries but those it found, so that a later --force
    removes exactly these."""
    m = _manifest(out) or {"kept": []}
    try:
        _write_manifest(out, {"kept": m["kept"], "written": sorted(_entries(out) - set(m["kept"]))})
    except OSError:
        pass  # a folder that cannot take the note: its outputs are written; a --force would keep them


def _remove_earlier_outputs(out: Path, keep: Path | None = None) -> None:
    """What an earlier mjforce command wrote into ``out``, as its manifest says (what it wrote,
    or, if it never finished, all it did not find there), deepest first: files, then the
    folders it made once they are empty; ``keep`` (a recording being written) and whatever else
    the folder holds (a user's own files, earlier runs kept in subfolders) stay. A folder from a
    version before the manifest loses the files those versions wrote at its top and their
    figures."""
    m = _manifest(out)
    if m is None:
        if not any((out / name).is_file() for name in ("metrics.json", "comparison.md", "study.toml")):
            return  # no mjforce output folder: nothing of ours to remove
        ours = [name for name in LEGACY_OUTPUTS if (out / name).is_file()]
        ours += [f"figures/{p.name}" for p in (out / "figures").glob("*.png")] + ["figures"]
    else:
        written = m.get("written")
        ours = written if isinstance(written, list) else sorted(_entries(out) - set(m["kept"]))
    ours += [p.name for p in out.glob(".*.tmp")]  # an interrupted write's
    for rel in sorted(set(ours), key=lambda r: -r.count("/")):
        path = out / rel
        if keep is not None and path.absolute() == keep.absolute():
            continue
        if path.is_file() or path.is_symlink():
            path.unlink()
        elif path.is_dir() and not any(path.iterdir()):
            path.rmdir()
    (out / MANIFEST).unlink(missing_ok=True)


def prepare_folder(out: Path, force: bool, resume: bool = False, keep: Path | None = None) -> None:
    """Make the output folder ready before a run: an existing, non-empty one is refused unless
    ``force`` (what an earlier mjforce command wrote there is removed first, but ``keep``) or
    ``resume`` (a study's or a tuning's: kept, to be finished); then note what it holds (its
    manifest: ``note_written`` tells a later --force what this command added) and check it can
    be written."""
    if out.exists() and not (force or resume) and not (out.is_dir() and not any(out.iterdir())):
        raise InputError(
            f"{out}: output folder already exists (--force on the command line, force=True from Python, writes into it)"
        )
    try:
        out.mkdir(parents=True, exist_ok=True)
        if force and not resume:
            _remove_earlier_outputs(out, keep)
        if not (resume and _manifest(out) is not None):
            kept = _entries(out) - ({keep.absolute().relative_to(out.absolute()).as_posix()} if keep and
                                    keep.absolute().is_relative_to(out.absolute()) else set())  # fmt: skip
            _write_manifest(out, {"kept": sorted(kept), "written": None})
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


def _column(name: str, index: tuple[int, ...]) -> str:
    """A component's column name: name[i], or name[i][j] for a series of matrices."""
    return name + "".join(f"[{i}]" for i in index)


def columns(series: dict[str, np.ndarray]) -> list[tuple[str, np.ndarray]]:
    """The series as columns, one per component: name, name[i], or name[i][j] for a series of
    matrices (the joints' anchors); the layout of timeseries.parquet, timeseries.csv and
    ``Run.dataframe``."""
    out: list[tuple[str, np.ndarray]] = []
    for name, a in series.items():
        if a.ndim == 1:
            out.append((name, a))
            continue
        for index in np.ndindex(*a.shape[1:]):
            out.append((_column(name, index), a[(slice(None), *index)]))
    return out


#: timeseries.parquet's key-value metadata: each series' row shape, so ``read_series`` rebuilds it
SHAPES_KEY = b"mjforce.shapes"


def write_series(series: dict[str, np.ndarray], out: Path, csv_too: bool = False) -> None:
    """timeseries.parquet (and timeseries.csv with ``csv_too``). Parquet's byte-stream-split
    encoding with zstd keeps a float column in about a third of its 8 bytes a value (docs/reference.md,
    "Outputs"), and pandas, polars and pyarrow read it without mjforce."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    cols = columns(series)
    shapes = json.dumps({name: list(a.shape[1:]) for name, a in series.items()})
    table = pa.table({c: np.ascontiguousarray(v) for c, v in cols}, metadata={SHAPES_KEY: shapes})
    floats = [c for c, v in cols if v.dtype.kind == "f"]

    def parquet(p: Path) -> None:
        pq.write_table(table, p, compression="zstd", use_dictionary=False, use_byte_stream_split=floats)

    _atomic(out / SERIES_FILE, parquet, sum(a.nbytes for a in series.values()))

    def write_csv(p: Path) -> None:
        with open(p, "w", newline="") as f:
            w = csv.writer(f)
            w.writerow([c for c, _ in cols])
            w.writerows(zip(*(col.astype(float) if col.dtype == bool else col for _, col in cols), strict=True))

    if csv_too:
        _atomic(out / "timeseries.csv", write_csv)


def read_series(path: str | Path) -> dict[str, np.ndarray]:
    """A run's time series as ``Run.series`` holds them (one array per signal, rows first), from
    its timeseries.parquet or the run folder that holds it."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    p = Path(path)
    if not p.exists():
        raise InputError(f"{p}: no such file or folder")
    try:
        table = pq.read_table(p / SERIES_FILE if p.is_dir() else p)
    except (OSError, pa.ArrowInvalid) as e:
        raise InputError(f"{p}: cannot be read as a time series ({str(e).splitlines()[0]})") from None
    meta = table.schema.metadata or {}
    if SHAPES_KEY not in meta:
        raise InputError(f"{p}: not a time series written by mjforce (no {SHAPES_KEY.decode()} metadata)")
    out: dict[str, np.ndarray] = {}
    for name, shape in json.loads(meta[SHAPES_KEY]).items():
        if not shape:
            out[name] = table.column(name).to_numpy()
            continue
        parts = [table.column(_column(name, index)).to_numpy() for index in np.ndindex(*shape)]
        out[name] = np.stack(parts, axis=1).reshape(table.num_rows, *shape)
    return out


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
        "estimator_sample": sim.estimator.sample,  # the estimate at t_k from q(t_k), or from samples before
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
    # comparison.md, results.csv and the study maps all show it, with the limit it was held to
    metrics["contact_lost"] = None if lost is None else bool(lost > cfg.contact_loss_limit_s)
    metrics["contact_loss_limit_s"] = cfg.contact_loss_limit_s
    # what the model-based plugins' model got wrong ({}: the exact model; mjforce.world.model_error)
    metrics["model_error"] = model_error.describe(model_error_of(sc))
    metrics["surface_error"] = surface_error_of(sc).describe()  # {}: the plan's surface is MuJoCo's
    # the truth's joint friction law as simulated, its defaults filled in (mjforce.world.joint_friction)
    metrics["joint_friction"] = cfg.joint_friction.describe()
    # a wrist sensor's tool, and what its compensation took it for (mjforce.instruments.wrist)
    metrics["wrist_sensor"] = cfg.wrist.describe() if cfg.wrist is not None else None
    metrics["targets"] = {
        k: sc[f"targets.{k}"] for k in ("rms_force_error_N", "rms_position_error_m", "contact_lost_s")
    }
    whole = isinstance(sim.task, ContactTask)  # approach, contact, slide, retract
    if whole:  # its transition's targets too (mjforce.engine.phases)
        peak = sc["targets.impact_peak_force_N"]
        f_max = float(np.max(sim.task.table(np.linspace(0.0, sim.task.t_retract, 1001)).force_N))
        metrics["targets"].update({
            "impact_peak_force_N": 1.5 * f_max if peak is None else peak,
            **{k: sc[f"targets.{k}"] for k in ("settle_time_s", "rms_normal_used_error_deg", "contact_losses")},
        })  # fmt: skip
        metrics["metrics_window"] = "the slide"
    # the window the metrics cover: [t_eval_s, end] or, too short a window, the whole run; a whole
    # task's slide
    start = cfg.t_eval_s if metrics["metrics_window"] in ("from t_eval_s", "the slide") else 0.0
    metrics["metrics_window_s"] = [start, min(sim_time, cfg.t_end_s)]
    # the verdict beside the numbers (None for a free-motion task: nothing to meet); a run stopped
    # before its end gets none (None), and what its metrics say so far under targets_so_far
    metrics["meets_targets"], metrics["targets_so_far"] = None, None
    if sim.task.in_contact:
        if result.status == "interrupted":
            metrics["targets_so_far"] = meets_targets({**metrics, "status": "ok"})
        else:
            metrics["meets_targets"] = meets_targets(metrics)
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
    stop: Callable[[], bool | str] | None = None,
    recorder: Recorder | None = None,
    sim: Simulation | None = None,
    series: bool = True,
    say: Callable[[str], None] | None = None,
    prepared: bool = False,
) -> RunOutcome:
    """Check, run and write one scenario (and its part of a Rerun recording) into ``out``, made
    ready first (``prepare_folder``, with ``force``) unless the caller ``prepared`` it.

    InputError before anything is written; ``sim`` may be given already built; ``series``
    False writes no time series (a study's points keep only their metrics by default); ``say``
    is told of a slow compile and a long run's time to go (``Simulation.run``).
    """
    sim = build(sc) if sim is None else sim
    if not prepared:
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
    if not prepared:  # the caller notes what it wrote when it has written the rest (a recording)
        note_written(out)
    return RunOutcome(sc, result, metrics, out, sim.surface)


#: the metrics that time the run (the machine's, not the simulation's: they differ run to run);
#: a study's metrics.json adds point_wall_s
TIMINGS = ("wall_time_s", "compile_s", "logging_s", "realtime_factor")

#: the rows of the comparison table: (metrics key, label, scale, format)
TABLE_ROWS = [
    ("status", "status", None, "{}"),
    ("metrics_window_s", "metrics window [s]", None, "{}"),
    ("meets_targets", "meets_targets", None, "{}"),  # the name scripts read, as in metrics.json
    ("contact_lost", "contact lost", None, "{}"),
    ("contact_loss_limit_s", "contact lost: more out of contact than [s]", 1.0, "{:.3f}"),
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


#: a compare's row for a scheme it did not run (stopped before it began)
NOT_RUN = {"status": "not run"}

#: rows shown only when a run has an observer
OBSERVER_ROWS = ("rms_observer_force_error_N", "rms_observer_normal_error_deg")


def _cell(metrics: dict[str, Any], key: str, scale: float | None, fmt: str) -> str:
    v = metrics.get(key)
    if key == "meets_targets" and metrics.get("targets_so_far") is not None:  # stopped before its end
        return f"no verdict (interrupted; {'within' if metrics['targets_so_far'] else 'outside'} them so far)"
    if key == "metrics_window_s" and isinstance(v, list):
        return f"{v[0]:g} to {v[1]:g}"
    if key == "rms_force_estimate_error_N" and v is None and metrics.get("force_measured"):
        return "n/a (measured)"
    if v is None:
        return "n/a"
    if isinstance(v, bool):
        return "yes" if v else "no"
    return fmt.format(v * scale if scale is not None else v)


def comparison_table(outcomes: dict[str, dict[str, Any]]) -> tuple[str, list[list[str]]]:
    """(markdown, csv rows) of the metrics side by side, each over its run's metrics window."""
    names = list(outcomes)
    rows = [["metric", *names]]
    for key, label, scale, fmt in TABLE_ROWS:
        if key in OBSERVER_ROWS and all(outcomes[n].get(key) is None for n in names):
            continue  # no run had an observer: no rows for it
        rows.append([label, *(_cell(outcomes[n], key, scale, fmt) for n in names)])
    windows = {tuple(m["metrics_window_s"]) for m in outcomes.values() if isinstance(m.get("metrics_window_s"), list)}
    if len(windows) == 1:
        ((a, b),) = windows
        over = f"[{a:g} s, {b:g} s]"
    else:
        over = "each run's metrics window"
    md = [f"Average performance over {over} (MuJoCo ground truth)", ""]
    md.append("| " + " | ".join(rows[0]) + " |")
    md.append("|" + "---|" * len(rows[0]))
    md.extend("| " + " | ".join(r) + " |" for r in rows[1:])
    return "\n".join(md) + "\n", rows


def write_comparison(outcomes: dict[str, RunOutcome | dict[str, Any]], out: Path) -> str:
    """comparison.md and .csv of the runs (a dict of metrics for a run that failed or did not
    run), and the comparison figures unless a run's scenario turned figures off."""
    metrics = {n: (o.metrics if isinstance(o, RunOutcome) else o) for n, o in outcomes.items()}
    md, rows = comparison_table(metrics)
    _atomic(out / "comparison.md", lambda p: p.write_text(md))

    def write_csv(p: Path) -> None:
        with open(p, "w", newline="") as f:
            csv.writer(f).writerows(rows)

    _atomic(out / "comparison.csv", write_csv)
    runs = {n: o.result.series for n, o in outcomes.items() if isinstance(o, RunOutcome)}
    if runs and all(o.scenario["outputs.figures"] for o in outcomes.values() if isinstance(o, RunOutcome)):
        first = next(o for o in outcomes.values() if isinstance(o, RunOutcome))
        from mjforce.outputs.figures import comparison_figures

        comparison_figures(runs, first.surface, out / "figures")
    return md
