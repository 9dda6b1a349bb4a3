"""mjforce from Python: load a scenario, run it, compare several, run a study.

    import mjforce
    sc = mjforce.load("paper-gpi", set={"estimator.params.Lambda": 50.0})
    r = mjforce.run(sc)                      # nothing written; r.metrics, r.series, r.status
    r = mjforce.run("paper-levant", out="runs/lev")   # the same outputs as ``mjforce run``, recording.rrd too
    runs = mjforce.compare(["paper-gpi", "paper-levant"], out="runs/paper")
    rows = mjforce.sweep("gpi-rate", out="runs/gpi-rate")
    pairs = mjforce.check(["paper-gpi", "my.toml"])   # load and build, to find problems first
    best = mjforce.tune("examples/tune-gpi-1khz.toml", out="runs/tune")  # Optuna; best.toml
    series = mjforce.read_series("runs/lev")   # a written run's timeseries.parquet, as r.series

Overrides (``set``) are a dict of dotted keys to Python values, or ``mjforce run``'s
"key=value" strings. Errors are the CLI's: ``InputError`` with the same one-line message.
The command line (``mjforce.cli``) calls these functions' parts; runs are the same to the bit.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from mjforce.errors import InputError
from mjforce.scenario.scenario import Scenario

if TYPE_CHECKING:
    from mjforce.engine.simulation import Simulation
    from mjforce.outputs.recording import Recorder, RecordingOptions

__all__ = ["InputError", "Run", "build", "check", "compare", "load", "read_series", "run", "sweep", "tune"]

Overrides = Mapping[str, Any] | Sequence[str] | None


def _overrides(set_: Overrides) -> list[str]:
    """A dict of Python values, or "key=value" strings, as the strings ``scenario.load`` reads."""
    if set_ is None:
        return []
    if isinstance(set_, Mapping):
        from mjforce.study.study import _literal

        return [f"{k}={_literal(v)}" for k, v in set_.items()]
    if isinstance(set_, str):
        raise InputError(f"set: give a dict or a list of 'key=value' strings, not the string {set_!r}")
    return list(set_)


def load(name_or_path: str | Path, set: Overrides = None) -> Scenario:
    """A checked scenario: a built-in name or a .toml file, with overrides (named "--set" in
    messages, as the CLI's are: the same one line)."""
    from mjforce.scenario import scenario

    return scenario.load(str(name_or_path), _overrides(set))


@dataclass
class Run:
    """One run's result.

    Attributes:
        scenario: the scenario it ran.
        status: how it ended ("ok", "diverged", "contact_lost", "failed", "interrupted").
        metrics: metrics.json's dict (figures of merit, ``meets_targets``, what it ran on).
        series: the recorded time series, as ``read_series`` gives timeseries.parquet's (SI units
            in the names).
        warnings: what the run warned about.
        folder: where its files were written, or None.
    """

    scenario: Scenario
    status: str
    metrics: dict[str, Any]
    series: dict[str, np.ndarray] = field(repr=False)
    warnings: list[str]
    folder: Path | None = None
    outcome: Any = field(default=None, repr=False)  #: the written run (mjforce.outputs.files.RunOutcome), with ``out``

    def dataframe(self) -> Any:
        """The series as a pandas DataFrame indexed by time, one column per component (as
        timeseries.parquet); needs pandas (``pip install pandas``)."""
        try:
            import pandas as pd
        except ImportError:
            raise ImportError("Run.dataframe needs pandas: pip install pandas") from None
        from mjforce.outputs.files import columns

        return pd.DataFrame(dict(columns(self.series))).set_index("t_s")


def recording_options(recording: Any, out: Path | None) -> RecordingOptions:
    """The recording ``run`` and ``compare`` are asked for (True: ``out``/recording.rrd, False, a
    file's path, or RecordingOptions) as options; ValueError for a file without an output folder,
    or a value of another kind."""
    from mjforce.outputs.recording import RecordingOptions

    if isinstance(recording, RecordingOptions):
        return recording
    if isinstance(recording, bool):
        return RecordingOptions(path=out / "recording.rrd" if recording and out is not None else None)
    if isinstance(recording, str | Path):
        if out is None:
            raise ValueError("recording: a recording file is written with the run's other outputs: give out too")
        return RecordingOptions(path=Path(recording))
    raise ValueError(f"recording: True, False, a file's path or RecordingOptions, not {recording!r}")


def recorder_for(options: RecordingOptions, checked: Sequence[tuple[Scenario, Simulation]]) -> Recorder | None:
    """One Rerun recording for these runs (one prefix each, side by side), or None if the
    options ask for none."""
    from mjforce.outputs.recording import Recorder

    if not options.enabled:
        return None
    labels = [sc.name for sc, _ in checked]
    name = labels[0] if len(labels) == 1 else "compare " + " ".join(labels)
    n, dim = max(sim.robot.n for _, sim in checked), max(sim.dim for _, sim in checked)
    return Recorder(options, labels, n, name, dim)


def run(
    scenario: Scenario | str | Path,
    out: str | Path | None = None,
    *,
    set: Overrides = None,
    force: bool = False,
    recording: bool | str | Path | RecordingOptions = True,
    progress: Callable[[int, int], None] | None = None,
    stop: Callable[[], bool | str] | None = None,
    say: Callable[[str], None] | None = None,
    recorder: Recorder | None = None,
    simulation: Simulation | None = None,
) -> Run:
    """Run a scenario (a loaded one, or a name or file with ``set``). With ``out``, write the
    files ``mjforce run`` writes there, the Rerun recording (``out``/recording.rrd) included
    unless ``recording`` says otherwise (False, another file, ``RecordingOptions``); ``force``
    to write into an existing folder (what an earlier run wrote there is removed first).

    Optional hooks: ``progress(step, steps)`` every 100 control steps; ``stop()`` asked every 50
    control steps, a true value ends the run as "interrupted" (what is recorded is kept; a string
    is the reason said, "SIGTERM" say); ``say(text)`` told of a slow first compile and of a long
    run's time to go; ``recorder`` (with ``out``) a Rerun recording of the caller's
    (``mjforce.outputs.recording.Recorder``) the run is logged into, in place of its own;
    ``simulation`` the scenario already built (``check``), not built again."""
    from mjforce.outputs.files import note_written, prepare_folder, run_metrics, run_scenario

    sc = scenario if isinstance(scenario, Scenario) else load(scenario, set)
    sim = build(sc) if simulation is None else simulation
    if out is None:
        if recorder is not None:
            raise ValueError("run: a recorder needs an output folder (out)")
        recording_options(recording, None)  # a file without a folder is refused
        steps = sim.config.steps
        result = sim.run(progress=(lambda k: progress(k, steps)) if progress else None, stop=stop, say=say)
        metrics = run_metrics(sc, sim, result)
        return Run(sc, result.status, metrics, result.series, metrics["warnings"])
    folder = Path(out)
    own = None
    if recorder is None:
        options = recording_options(recording, folder)
        prepare_folder(folder, force)  # before the recording's file is opened in it
        own = recorder = recorder_for(options, [(sc, sim)])
    else:  # the caller's recording (a compare's, in the folder above) is not an earlier output
        prepare_folder(folder, force, keep=recorder.options.path)
    try:
        o = run_scenario(sc, folder, progress=progress, stop=stop, recorder=recorder, sim=sim, say=say, prepared=True)
    finally:
        problem = own.close() if own is not None else ""
        note_written(folder)
    warnings = [*o.metrics["warnings"], *([problem] if problem else [])]
    return Run(sc, o.metrics["status"], o.metrics, o.result.series, warnings, folder, o)


def read_series(path: str | Path) -> dict[str, np.ndarray]:
    """A written run's time series (its timeseries.parquet, or the run's folder) as ``Run.series``
    holds them: one array per signal, rows first, SI units in the names."""
    from mjforce.outputs.files import read_series as read

    return read(path)


def build(scenario: Scenario) -> Simulation:
    """A loaded scenario as a runnable ``Simulation``: every check that can be made before a
    run (model, surface, task, plugins and their parameters) made, an ``InputError`` if one fails."""
    from mjforce.scenario.build import build as build_simulation

    return build_simulation(scenario)


def check(scenarios: Iterable[Scenario | str | Path], set: Overrides = None) -> list[tuple[Scenario, Simulation]]:
    """Load (with ``set``) and build several scenarios, as ``compare`` does before it runs any:
    an ``InputError`` naming the scenario a problem is in, and one if two share a name."""
    loaded = []
    for s in scenarios:
        if isinstance(s, Scenario):
            loaded.append(s)
            continue
        try:
            loaded.append(load(s, set))
        except InputError as e:  # an override can fit one scenario and not another: say which
            raise InputError(f"{s}: {e}" if not str(e).startswith(str(s)) else str(e)) from None
    names = [sc.name for sc in loaded]
    if len(dict.fromkeys(names)) != len(names):
        raise InputError(f"compare: two scenarios share a name: {names}")
    built = []
    for sc in loaded:
        try:
            built.append((sc, build(sc)))
        except InputError as e:
            raise InputError(f"{sc.name}: {e}" if not str(e).startswith(str(sc.source)) else str(e)) from None
    return built


def compare(
    scenarios: Iterable[Scenario | str | Path],
    out: str | Path | None = None,
    *,
    set: Overrides = None,
    force: bool = False,
    recording: bool | str | Path | RecordingOptions = True,
    progress: Callable[[int, int], None] | None = None,
    stop: Callable[[], bool | str] | None = None,
) -> dict[str, Run]:
    """Run several scenarios (the same overrides for each), every one checked first
    (``check``), by name. With ``out``, each run's files in ``out/<name>``, comparison.md/csv
    and the comparison figures beside them, and one Rerun recording of them all
    (``out``/recording.rrd, or as ``recording`` says, as in ``run``). ``progress`` and ``stop``
    as in ``run``; once ``stop()`` says so, the scenarios not yet run are left out."""
    from mjforce.outputs.files import NOT_RUN, note_written, prepare_folder, write_comparison

    checked = check(scenarios, set)
    recorder = None
    if out is not None:
        options = recording_options(recording, Path(out))
        prepare_folder(Path(out), force)
        recorder = recorder_for(options, checked)
    runs: dict[str, Run] = {}
    problem = ""
    reason = ""  # why the scenarios not run were not: the table says so
    try:
        for sc, sim in checked:
            if not reason and stop is not None and (asked := stop()):
                reason = asked if isinstance(asked, str) else "stop() asked for it"
            if reason:
                continue
            folder = None if out is None else Path(out) / sc.name
            runs[sc.name] = run(sc, folder, force=True, recording=False, progress=progress, stop=stop,
                                recorder=recorder, simulation=sim)  # fmt: skip
    finally:
        if recorder is not None:
            problem = recorder.close()
    if problem and runs:
        next(reversed(runs.values())).warnings.append(problem)
    if out is not None:
        table = {sc.name: runs[sc.name].outcome if sc.name in runs else dict(NOT_RUN, reason=f"stopped before it "
                 f"began ({reason})") for sc, _ in checked}  # fmt: skip
        write_comparison(table, Path(out))
        note_written(Path(out))
    return runs


def sweep(
    study: str | Path, out: str | Path, workers: int | None = None, *, resume: bool = False, force: bool = False
) -> list[dict[str, Any]]:
    """Run a study (a built-in name or a study file) into ``out`` on local worker processes, as
    ``mjforce sweep`` does (results.csv, theory, figures); its results rows (results.csv's)."""
    import os

    from mjforce.study import study as studies
    from mjforce.study import sweeps

    st = studies.load(str(study))  # every point's scenario checked before anything runs
    folder = Path(out)
    todo, _ = sweeps.prepare(st, folder, resume, force)
    pool = sweeps.LocalPool(workers or os.cpu_count() or 1, False)
    try:
        sweeps.run_local(st, folder, pool, todo, lambda index, status: None, lambda: False)
    except BaseException:
        pool.terminate()  # Ctrl-C: the finished points stay; resume=True runs the rest
        raise
    pool.close()
    return sweeps.finish(st, folder)[0]


def tune(
    space: str | Path,
    out: str | Path,
    workers: int | None = None,
    *,
    trials: int | None = None,
    resume: bool = False,
    force: bool = False,
) -> dict[str, Any]:
    """Tune a scenario's keys as ``mjforce tune`` does (a space file: ``mjforce.study.tune``)
    into ``out`` on local worker processes: trials.csv, best.toml, validate.csv, the plots.
    Returns {"best": the best trial's keys, "objective": its score, "summary": the line the
    CLI prints, "study": the Optuna study}."""
    import os

    from mjforce.study import tune as tuning

    sp = tuning.load(str(space), trials)
    study = tuning.tune(sp, Path(out), workers or os.cpu_count() or 1, None, resume, force)
    line = tuning.finish(sp, study, Path(out))
    best = study.best_trial if tuning._complete(study) else None
    return {"best": dict(best.params) if best else {}, "objective": best.value if best else None, "summary": line,
            "study": study}  # fmt: skip
