"""mjforce: simulate hybrid position/force control of a robot sliding on a surface in MuJoCo,
with the GPI observer or the Levant differentiator, and compare the estimates with the truth.

Exit codes: 0 success, 1 the run failed (diverged, or a check did not pass), 2 bad
input, 130 interrupted (Ctrl-C), 143 terminated (SIGTERM), 129 hung up (SIGHUP); an
interrupted run writes what it recorded.
Errors are one line on stderr; ``--debug`` shows the traceback instead.
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
import time
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from mjforce.errors import InputError, OutputError

if TYPE_CHECKING:
    from mjforce.study.sweeps import LocalPool

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT, EXIT_INTERRUPTED = 0, 1, 2, 130


def _validate_model(args: argparse.Namespace) -> int:
    from mjforce.scenario.build import load_model
    from mjforce.scenario.scenario import built_in_names, load
    from mjforce.world.model import EXAMPLE_ROBOTS, load_robot
    from mjforce.world.validate import TOLERANCE, compare

    def robot_of(name: str):  # a scenario's composed scene, or a robot
        if name in built_in_names() or name.endswith(".toml"):
            return load_model(load(name))
        return load_robot(name)

    scenes = ["ur5-sphere-gpi", "ur5-plane-gpi", "panda-sphere-gpi", "panda-plane-gpi"]
    names = args.model or ["paper", *EXAMPLE_ROBOTS, *scenes]
    worst = 0.0
    print(f"Pinocchio vs MuJoCo, {args.states} random states each (relative error, tol {TOLERANCE:g})")
    print(f"{'model':<24} {'n':>3} {'H':>10} {'Cqd+g':>10} {'g':>10} {'J':>10}")
    for name in names:
        robot = robot_of(name)
        a = compare(robot, states=args.states, seed=args.seed)
        worst = max(worst, a.worst())
        flag = "" if a.ok() else "  FAIL"
        print(f"{name!s:<24} {robot.n:>3} {a.H:10.2e} {a.bias:10.2e} {a.gravity:10.2e} {a.jacobian:10.2e}{flag}")
    ok = worst <= TOLERANCE
    print(f"largest disagreement {worst:.2e}: {'ok' if ok else 'exceeds tolerance'}")
    return EXIT_OK if ok else EXIT_FAILED


#: the signals that stop a run cleanly, and the exit code each ends with (128 + its number)
STOP_SIGNALS = {signal.SIGINT: 130, signal.SIGTERM: 143, signal.SIGHUP: 129}
#: how a stop signal is said in a run's reason (metrics.json, the summary line)
SIGNAL_REASONS = {
    signal.SIGINT: "SIGINT: Ctrl-C",
    signal.SIGTERM: "SIGTERM: terminated by a timeout, a job scheduler or kill",
    signal.SIGHUP: "SIGHUP: the terminal was closed",
}


class _Interrupt:
    """Ctrl-C (SIGINT), SIGTERM (timeout, a job scheduler) and SIGHUP (a closed terminal) ask
    the running simulation to stop at the current step; what it recorded is written."""

    def __init__(self) -> None:
        self.requested = False
        self.signum: int | None = None
        self._old: dict[int, object] = {}

    def __enter__(self) -> _Interrupt:
        for sig in STOP_SIGNALS:
            self._old[sig] = signal.signal(sig, self._handle)
        return self

    def _handle(self, signum: int, frame: object) -> None:
        self.requested = True
        self.signum = self.signum or signum

    def __exit__(self, *exc: object) -> None:
        for sig, old in self._old.items():
            signal.signal(sig, old)

    def __call__(self) -> str:
        """The stop's reason once a signal came ("" before): the run's stop() hook."""
        return SIGNAL_REASONS[self.signum] if self.requested and self.signum in SIGNAL_REASONS else ""

    def code(self, code: int) -> int:
        """The exit code for a run that ended with ``code``: the signal's if it was interrupted."""
        return STOP_SIGNALS.get(self.signum, EXIT_INTERRUPTED) if code == EXIT_INTERRUPTED else code


def _progress(quiet: bool, label: str):
    """A tqdm bar on a terminal (stderr), nothing otherwise; returns (callback, close)."""
    if quiet or not sys.stderr.isatty():
        return None, lambda: None
    from tqdm import tqdm

    bar = tqdm(total=None, desc=label, unit="step", leave=False, dynamic_ncols=True)

    def update(k: int, total: int) -> None:
        bar.total = total
        bar.n = k
        bar.refresh()

    return update, bar.close


def _default_out(name: str) -> Path:
    return Path("runs") / f"{name}-{time.strftime('%Y%m%d-%H%M%S')}"


def _run_one(sc, sim, out: Path, quiet: bool, interrupt: _Interrupt, force: bool, recording=False, recorder=None):
    """``mjforce.run`` into ``out`` with a progress bar, Ctrl-C and the recording (its own, as
    ``recording`` says, or a compare's ``recorder``)."""
    from mjforce import api

    update, close = _progress(quiet, sc.name)
    try:

        def say(text: str) -> None:  # a slow compile, a long run's time to go: even when not a terminal
            print(f"mjforce: {sc.name}: {text}", file=sys.stderr, flush=True)

        return api.run(sc, out, force=force, recording=recording, progress=update, stop=interrupt, say=say,
                       recorder=recorder, simulation=sim)  # fmt: skip
    finally:
        close()


def _check_rrd(args: argparse.Namespace) -> None:
    """--rrd must name a file in a folder that exists and can be written."""
    if not args.rrd or args.no_rrd:
        return
    path = Path(args.rrd)
    if path.is_dir():
        raise InputError(f"--rrd: {path}: is a folder; give a file name such as {path / 'recording.rrd'}")
    if path.parent.exists() and not path.parent.is_dir():
        raise InputError(f"--rrd: {path}: {path.parent} is not a folder")
    if not path.parent.is_dir():
        raise InputError(f"--rrd: {path}: the folder {path.parent} does not exist")
    probe = path.parent / f".mjforce-write-test-{os.getpid()}"
    try:
        probe.write_text("")
        probe.unlink()
    except OSError as e:
        raise InputError(f"--rrd: {path}: the folder {path.parent} cannot be written: {e.strerror or e}") from None


def _check_viewer(args: argparse.Namespace) -> None:
    """--spawn needs the viewer, --connect one listening: find out before anything is written."""
    from mjforce.outputs.recording import viewer_executable, viewer_reachable

    _check_rrd(args)
    if args.spawn and viewer_executable() is None:
        raise InputError("--spawn: the Rerun viewer (`rerun`, from rerun-sdk) is not installed")
    if args.connect is not None and not viewer_reachable(args.connect):
        raise InputError(f"--connect: no Rerun viewer is listening at {args.connect} (start one with `rerun`)")


def _rrd_path(args: argparse.Namespace, out: Path) -> Path | None:
    """Where the recording file goes, or None (--no-rrd)."""
    return None if args.no_rrd else Path(args.rrd) if args.rrd else out / "recording.rrd"


def _recording(args: argparse.Namespace, out: Path):
    """The Rerun recording the options ask for (``mjforce.outputs.recording.RecordingOptions``)."""
    from mjforce.outputs.recording import RecordingOptions

    return RecordingOptions(path=_rrd_path(args, out), spawn=args.spawn, connect=args.connect)


def _add_run_flags(p: argparse.ArgumentParser, default_out: str) -> None:
    """The options run and compare share: output, overrides, progress and the recording."""
    p.add_argument("--out", help=f"output folder (default {default_out})")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a key (repeatable)")
    p.add_argument("--force", action="store_true", help="write into an existing output folder")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    g = p.add_argument_group("Rerun recording")
    g.add_argument("--no-rrd", action="store_true", help="do not write recording.rrd")
    g.add_argument("--rrd", metavar="PATH", help="write the recording here instead of <out>/recording.rrd")
    g.add_argument("--spawn", action="store_true", help="open a Rerun viewer and stream to it (needs a display)")
    g.add_argument(
        "--connect",
        nargs="?",
        const="rerun+http://127.0.0.1:9876/proxy",
        metavar="ADDR",
        help="stream to a running Rerun viewer (default rerun+http://127.0.0.1:9876/proxy)",
    )


def _say_before_run(sc, sim) -> None:
    """The scenario's warnings (dropped parameters, ...) and a very long run's, once each."""
    from mjforce.scenario.budget import long_run

    for w in [*sc.warnings, long_run(sc, sim)]:
        if w:
            print(f"mjforce: warning: {w}", file=sys.stderr)


def _warn(r) -> None:
    """The run's own warnings (the scenario's were said before it started)."""
    for w in r.warnings:
        if w not in r.scenario.warnings:
            print(f"mjforce: warning: {r.scenario.name}: {w}", file=sys.stderr)


def _status_code(status: str) -> int:
    return {"ok": EXIT_OK, "interrupted": EXIT_INTERRUPTED}.get(status, EXIT_FAILED)


def _verdict(m: dict) -> str:
    """The summary line's verdict: whether the run meets its targets, or, stopped before its end,
    that it has no verdict and what its metrics say over the part it ran."""
    if m.get("targets_so_far") is not None:
        a, b = m["metrics_window_s"]
        so_far = "within" if m["targets_so_far"] else "OUTSIDE"
        return (f" at t = {b:.3f} s of {m['duration_s']:g} s: not finished, no verdict; over [{a:g} s, {b:.3f} s] "
                f"its metrics are {so_far} the targets")  # fmt: skip
    return {True: ", meets the targets", False: ", MISSES THE TARGETS", None: ""}[m.get("meets_targets")]


def _transition(m: dict, f: Callable[[str, float, str, str], str]) -> str:
    """A whole task's transition in words (mjforce.engine.phases)."""
    return (f"; contact at {f('contact_made_s', 1, '{:.3f}', 's')}, impact peak "
            f"{f('impact_peak_force_N', 1, '{:.1f}', 'N')}, settled in {f('settle_time_s', 1, '{:.3f}', 's')}, "
            f"{m.get('contact_losses')} contact losses, normal used RMS "
            f"{f('rms_normal_used_error_deg', 1, '{:.2f}', 'deg')}")  # fmt: skip


def _summary(o) -> str:
    m = o.metrics
    compiled = m.get("compile_s") or 0.0  # worth a word only the first time

    def f(key: str, scale: float, fmt: str, unit: str) -> str:
        return "n/a" if m.get(key) is None else fmt.format(m[key] * scale) + " " + unit

    limit, lost = m.get("contact_loss_limit_s") or 0.0, bool(m.get("contact_lost"))
    return (
        f"{o.scenario.name}: {m['status']}"
        + (f" ({m['reason']})" if m.get("reason") else "")
        + (f", BUT CONTACT LOST: {m['contact_lost_s']:.3f} s out of contact (more than {limit:g} s)" * lost)
        + _verdict(m)
        + f"; position RMS {f('rms_position_error_m', 1e3, '{:.3f}', 'mm')}"
        + f", force RMS {f('rms_force_error_N', 1, '{:.3f}', 'N')}"
        + f", velocity estimate RMS {f('rms_velocity_error_rad_s', 1, '{:.2e}', 'rad/s')}"
        + f", out of contact {f('contact_lost_s', 1, '{:.3f}', 's')}"
        + (_transition(m, f) if "settle_time_s" in m.get("targets", {}) else "")
        + "".join(
            f"; {what}: " + ", ".join(f"{k} = {v}" for k, v in m[key].items())
            for key, what in (("model_error", "model error"), ("surface_error", "surface error"))
            if m.get(key)
        )
        + (f"; kernels compiled in {compiled:.1f} s (once: numba caches them)" if compiled >= 1.0 else "")
        + f" -> {o.folder}"
    )


def _cmd_run(args: argparse.Namespace) -> int:
    from mjforce import api
    from mjforce.scenario import budget

    sc = api.load(args.scenario, args.set)
    sim = api.build(sc)
    _check_viewer(args)
    out = Path(args.out) if args.out else _default_out(sc.name)
    budget.check([(sc, sim)], out, _rrd_path(args, out))
    _say_before_run(sc, sim)
    # from before the folder exists, a stop signal ends the run cleanly: it writes what it has
    existed = out.exists()
    with _Interrupt() as interrupt:
        o = _run_one(sc, sim, out, args.quiet, interrupt, args.force, recording=_recording(args, out))
    if o.metrics["status"] == "interrupted" and not o.metrics.get("t_end_s") and not existed:
        import shutil

        shutil.rmtree(out, ignore_errors=True)  # stopped before its first step: nothing to keep
        print(f"mjforce: interrupted before the run started: nothing written to {out}", file=sys.stderr)
        return interrupt.code(EXIT_INTERRUPTED)
    _warn(o)
    print(_summary(o))
    return interrupt.code(_status_code(o.metrics["status"]))


PAPER = ("paper-gpi", "paper-levant")


def _cmd_compare(args: argparse.Namespace) -> int:
    from mjforce import api
    from mjforce.outputs.files import NOT_RUN, note_written, prepare_folder, write_comparison
    from mjforce.scenario import budget

    names = [n for arg in args.scenarios for n in (PAPER if arg == "paper" else (arg,))]
    checked = api.check(names, args.set)  # every scenario loaded and built before any run
    scenarios, sims = [sc for sc, _ in checked], [sim for _, sim in checked]
    _check_viewer(args)
    out = Path(args.out) if args.out else _default_out("compare")
    budget.check(list(zip(scenarios, sims, strict=True)), out, _rrd_path(args, out))
    for sc, sim in zip(scenarios, sims, strict=True):
        _say_before_run(sc, sim)
    outcomes: dict = {}
    code = EXIT_OK
    with _Interrupt() as interrupt:
        prepare_folder(out, args.force)
        recorder = api.recorder_for(_recording(args, out), checked)
        try:
            for sc, sim in zip(scenarios, sims, strict=True):
                if interrupt():  # the rest are not run: the table and the console say so
                    outcomes[sc.name] = dict(NOT_RUN, reason=f"stopped before it began ({interrupt()})")
                    print(f"mjforce: {sc.name}: not run ({interrupt()})", file=sys.stderr)
                    continue
                try:
                    o = _run_one(sc, sim, out / sc.name, args.quiet, interrupt, True, recorder=recorder)
                except Exception as e:  # one failing scheme does not stop the others
                    if args.debug:
                        raise
                    print(f"mjforce: error: {sc.name}: {type(e).__name__}: {e}", file=sys.stderr)
                    outcomes[sc.name] = {"status": "failed", "reason": f"{type(e).__name__}: {e}"}
                    code = max(code, EXIT_FAILED) if code != EXIT_INTERRUPTED else code
                    continue
                outcomes[sc.name] = o.outcome
                _warn(o)
                print(_summary(o))
                status_code = _status_code(o.metrics["status"])
                code = EXIT_INTERRUPTED if EXIT_INTERRUPTED in (code, status_code) else max(code, status_code)
        finally:
            if recorder is not None and (problem := recorder.close()):
                print(f"mjforce: warning: {problem}", file=sys.stderr)
    md = write_comparison(outcomes, out)
    note_written(out)
    print()
    print(md, end="")
    figures = f", {out / 'figures'}" if (out / "figures").is_dir() else ""
    print(f"\nwritten: {out / 'comparison.md'}, {out / 'comparison.csv'}{figures}")
    return interrupt.code(code)


def _cmd_sweep(args: argparse.Namespace) -> int:
    from mjforce.study import sweeps as sweep

    workers = args.workers or os.cpu_count() or 1
    # the local workers start (and import MuJoCo, Pinocchio, numba) while the study is checked
    pool = sweep.LocalPool(workers, args.keep_series) if args.ray is None else None
    try:
        code = _sweep(args, pool, workers)
    except BaseException:
        if pool is not None:
            pool.terminate()  # a bad study, or Ctrl-C: nothing to wait for
        raise
    if pool is not None:
        pool.close()
    return code


def _sweep(args: argparse.Namespace, pool: LocalPool | None, workers: int) -> int:
    from mjforce.study import study as studies
    from mjforce.study import sweeps as sweep

    st = studies.load(args.study)  # every point's scenario checked (and built) before anything runs
    out = Path(args.out) if args.out else _default_out(f"sweep-{st.source.stem}")
    if out.exists() and not (args.resume or args.force):
        raise InputError(f"{out}: output folder already exists (use --resume to finish it, --force to overwrite)")
    if args.ray is not None:  # before anything is written
        sweep.connect_ray(args.ray)
    todo, done = sweep.prepare(st, out, args.resume, args.force)
    print(f"{st.source.name}: {len(st.points)} points ({done} already done), {workers} workers -> {out}")
    bar, close = _progress(args.quiet, "points")
    finished = [0]

    def tick(index: int, status: str) -> None:
        finished[0] += 1
        if bar is not None:
            bar(finished[0], len(todo))

    with _Interrupt() as interrupt:
        try:
            if args.ray is not None:
                sweep.run_ray(st, out, args.ray, args.keep_series, todo, tick, interrupt)
            else:
                sweep.run_local(st, out, pool, todo, tick, interrupt)
        finally:
            close()
    rows, theory = sweep.finish(st, out)
    if theory is not None:
        from mjforce.study import theories

        print(theories.summary(st.theory, theory))
    for line in sweep.warning_lines(rows):
        print(line, file=sys.stderr)
    if st.measure == "friction-law":
        from mjforce.study import friction_law

        print(sweep.summary(rows, friction_law.METRICS, runs=False))
        print(f"written: {out / 'results.csv'}, {out / friction_law.TABLE}, {out / 'figures'}")
    else:
        print(sweep.summary(rows))
        print(f"written: {out / 'results.csv'}, {out / 'figures'}")
    if interrupt():
        print("mjforce: interrupted: finished points kept; --resume runs the rest", file=sys.stderr)
        return interrupt.code(EXIT_INTERRUPTED)
    return EXIT_OK if len(rows) == len(st.points) else EXIT_FAILED


def _cmd_tune(args: argparse.Namespace) -> int:
    from mjforce.study import sweeps, tune

    space = tune.load(args.space, args.trials)  # every range's ends and variant built before anything runs
    out = Path(args.out) if args.out else _default_out(f"tune-{space.source.stem}")
    tune.check_folder(out, args.resume, args.force)  # refused before anything is said or started
    if args.ray is not None:  # before anything is written
        sweeps.connect_ray(args.ray)
    workers = args.workers or os.cpu_count() or 1
    print(
        f"{space.source.name}: {space.trials} trials of {space.scenario}, {space.sampler}, {workers} workers -> {out}"
    )
    bar, close = _progress(args.quiet, "trials")
    with _Interrupt() as interrupt:
        try:
            study = tune.tune(space, out, workers, args.ray, args.resume, args.force, bar, interrupt)
        finally:
            close()
    print(tune.finish(space, study, out))
    if interrupt():
        print("mjforce: interrupted: finished trials kept; --resume goes on", file=sys.stderr)
        return interrupt.code(EXIT_INTERRUPTED)
    return EXIT_OK


def _cmd_leaderboard(args: argparse.Namespace) -> int:
    from mjforce.study import leaderboard as lb

    table = lb.CONTROLLER_ENTRIES if args.rank == "controllers" else lb.ENTRIES
    conditions = lb.pick("conditions", _names(args.conditions), lb.CONDITIONS)
    entries = lb.pick("entries", _names(args.entries), table)
    out = Path(args.out or ("runs/controller-board" if args.rank == "controllers" else "runs/leaderboard"))
    workers = args.workers or os.cpu_count() or 1
    print(f"leaderboard: {len(entries)} entries under {len(conditions)} conditions, {workers} workers -> {out}")
    say = (lambda text: None) if args.quiet else print
    with _Interrupt() as interrupt:
        rows = lb.run(out, conditions, entries, workers, args.trials, args.force, say, interrupt, table)
    print(f"written: {out / 'leaderboard.md'}, {out / 'leaderboard.csv'} ({len(rows)} rows)")
    if interrupt():
        print("mjforce: interrupted: the entries tuned so far are kept; run again to go on", file=sys.stderr)
        return interrupt.code(EXIT_INTERRUPTED)
    return EXIT_OK


def _names(text: str | None) -> list[str] | None:
    """'a,b' -> ['a', 'b']; None for none given."""
    return [n.strip() for n in text.split(",") if n.strip()] if text else None


def _cmd_bench(args: argparse.Namespace) -> int:
    from mjforce.bench import COMPOSED, format_table, run_bench, write_json
    from mjforce.plugins import registry

    estimators = tuple(_names(args.estimators) or ())
    known = [*registry.names(registry.ESTIMATORS), *COMPOSED]
    for name in estimators:
        if name not in known:
            raise InputError(f"--estimators: unknown estimator {name!r}; known: {', '.join(known)}")
    controllers = tuple(_names(args.controllers) or ())
    laws = registry.names(registry.CONTROLLERS)
    for name in controllers:
        if name not in laws:
            raise InputError(f"--controllers: unknown controller {name!r}; known: {', '.join(laws)}")
    report = run_bench(quick=args.quick, repeats=args.repeats, estimators=estimators, controllers=controllers)
    print(format_table(report))
    if args.json:
        write_json(report, Path(args.json))
        print(f"written: {args.json}")
    return EXIT_OK


def _cmd_list(args: argparse.Namespace) -> int:
    from mjforce.plugins import registry
    from mjforce.scenario.scenario import built_in_names, load, read_toml
    from mjforce.study.study import built_in_studies
    from mjforce.study.study import resolve as resolve_study

    print("built-in scenarios:")
    for name in built_in_names():
        print(f"  {name:<18} {load(name)['description']}")
    print("built-in studies (mjforce sweep):")
    for name in built_in_studies():
        print(f"  {name:<18} {read_toml(resolve_study(name)).get('description', '')}")
    for title, group in (
        ("estimators", registry.ESTIMATORS),
        ("controllers", registry.CONTROLLERS),
    ):
        print(f"{title}:")
        for name in registry.names(group):
            cls = registry.load(group, name)
            first = " ".join((cls.__doc__ or "").strip().split("\n\n")[0].split())  # the first paragraph
            print(f"  {name:<18} {first or cls.__name__}")
    return EXIT_OK


def _cmd_show(args: argparse.Namespace) -> int:
    from mjforce.scenario.scenario import load
    from mjforce.scenario.show import scenario_toml

    print(scenario_toml(load(args.scenario, args.set)), end="")
    return EXIT_OK


def _count(minimum: int):
    """An argparse type: a whole number >= minimum."""

    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be a whole number, got {text!r}") from None
        if v < minimum:
            raise argparse.ArgumentTypeError(f"must be >= {minimum}, got {v}")
        return v

    return parse


def _positive_float(text: str) -> float:
    """An argparse type: a finite number > 0."""
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number, got {text!r}") from None
    if not (v > 0 and v < float("inf")):
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text}")
    return v


def _cmd_stability(args: argparse.Namespace) -> int:
    """The GPI scheme's loop in contact, linearised along the scenario's plan (mjforce.study.stability)."""
    import numpy as np

    from mjforce.scenario.build import build
    from mjforce.scenario.scenario import load
    from mjforce.study.stability import critical_Lambda, normal_gain, plan_postures, predict, scheme

    sc = load(args.scenario, args.set)
    sim = build(sc)
    try:
        gpi, hybrid, source = scheme(sim)
    except ValueError as e:
        key = "estimator.name" if sc["estimator.name"] != "gpi" else "controller.name"
        raise InputError(f"{sc.where(key)}: {key}: {e}") from None
    dyn, surf, dt = sim.robot.dynamics, sim.surface, sim.config.control_dt_s
    cfg = sim.config
    times = np.arange(cfg.t_eval_s, cfg.duration_s + 1e-9, args.every)
    postures = sim.task.table(times).qd
    kv = float(np.mean(np.atleast_1d(hybrid.Kv)))
    print(f"{sc.name}: GPI p = {gpi.p}, Lambda = {gpi.Lambda}, Kp = {hybrid.Kp}, Kv = {hybrid.Kv}, Ki = {hybrid.Ki}, "
          f"kFi = {hybrid.kFi}, force from the {source}; control period {dt:g} s")  # fmt: skip
    print(f"{'t [s]':>6} {'a [1/s]':>8} {'slowest mode s [1/s]':>24} {'least damped':>22} {'stable':>7}")
    worst = None
    for t, q in zip(times, postures, strict=True):
        p = predict(dyn, surf, q, gpi, hybrid, dt, source)
        ld = p.least_damped
        a = normal_gain(dyn, surf, q, kv)
        s0 = p.slowest.s
        print(f"{t:6.2f} {a:8.1f} {s0.real:+11.4f} {s0.imag:+11.4f}j {ld.frequency_hz:8.3f} Hz, {ld.damping:+7.3f} "
              f"{'yes' if p.stable else 'NO':>7}")  # fmt: skip
        if worst is None or ld.damping < worst[1]:
            worst = (t, ld.damping, ld.frequency_hz, p.stable)
    qs = plan_postures(sim)
    crit = critical_Lambda(dyn, surf, qs, gpi, hybrid, dt, source)
    crit_c = critical_Lambda(dyn, surf, qs, gpi, hybrid, None, source)
    t, z, f, _ = worst
    print(f"least damped along the plan: {z:+.3f} at {f:.3f} Hz, t = {t:.2f} s")
    print(f"critical Lambda (the same on every joint) along the plan: {crit:.4g} at {dt:g} s, {crit_c:.4g} in "
          "continuous time")  # fmt: skip
    stable = all(predict(dyn, surf, q, gpi, hybrid, dt, source).stable for q in qs)
    print(f"predicted: {'stable' if stable else 'UNSTABLE'} along the plan (linearised; joint Coulomb friction, "
          "eq. (20) and the clutch left out: docs/results.md)")  # fmt: skip
    return EXIT_OK if stable else EXIT_FAILED  # README's exit codes: 1, a check did not pass


class _Parser(argparse.ArgumentParser):
    """argparse with mjforce's one-line errors (exit 2), for the subcommands too."""

    def error(self, message: str) -> None:  # type: ignore[override]
        if "arguments are required: command" in message:
            message = "no command given; one of: " + ", ".join(COMMANDS)
        where = self.prog.removeprefix("mjforce").strip()  # "run", "sweep", ... or the top level
        print(f"mjforce: error: {where + ': ' if where else ''}{message} (see {self.prog} --help)", file=sys.stderr)
        raise SystemExit(EXIT_BAD_INPUT)


def _add_worker_flags(p: argparse.ArgumentParser) -> None:
    """Where sweep's points and tune's trials run: local workers, or a Ray cluster."""
    p.add_argument("--workers", type=_count(1), help="local worker processes (default: every core)")
    p.add_argument(
        "--ray",
        nargs="?",
        const="auto",
        metavar="ADDRESS",
        help="run on a Ray cluster ('auto', a head node's address, or 'local': a Ray instance started here)",
    )


def build_parser() -> argparse.ArgumentParser:
    from mjforce import __version__

    head, _, tail = __doc__.partition("\n\n")
    p = _Parser(prog="mjforce", description=head.replace("\n", " "), epilog=tail.replace("``", ""))
    p.add_argument("--version", action="version", version=f"mjforce {__version__}")
    p.add_argument("--debug", action="store_true", help="show tracebacks")
    sub = p.add_subparsers(dest="command", required=True)

    v = sub.add_parser("validate-model", help="compare Pinocchio with MuJoCo on random states")
    v.add_argument(
        "model",
        nargs="*",
        help="'paper', an example-robot-data name (double_pendulum, ur5, z1), an MJCF file, or a scenario "
        "(built-in name or .toml: its composed scene, robot, tool and surface); default: all built-in robots "
        "and the UR5 scenes",
    )
    v.add_argument("--states", type=_count(1), default=100, help="random states per model (>= 1)")
    v.add_argument("--seed", type=_count(0), default=0)
    v.set_defaults(func=_validate_model)

    r = sub.add_parser("run", help="run one scenario headless and write its outputs")
    r.add_argument("scenario", help="a built-in scenario name or a .toml file")
    _add_run_flags(r, "runs/<scenario>-<timestamp>")
    r.set_defaults(func=_cmd_run)

    c = sub.add_parser("compare", help="run several scenarios and tabulate them ('paper': the two schemes)")
    c.add_argument("scenarios", nargs="+", help="scenario names or files, or 'paper'")
    _add_run_flags(c, "runs/compare-<timestamp>")
    c.set_defaults(func=_cmd_compare)

    b = sub.add_parser("bench", help="time the closed loop against raw MuJoCo stepping, side by side")
    b.add_argument("--quick", action="store_true", help="0.5 s of simulation, one repetition (a smoke run)")
    b.add_argument("--repeats", type=_count(1), help="repetitions per case (default 3, quick 1)")
    b.add_argument("--json", metavar="PATH", help="also write the figures as JSON")
    b.add_argument("--estimators", help="comma-separated: also the Levant scheme with each in place of Levant's, "
                   "at 1 kHz (b) and the paper rate (c) (levant-implicit+momentum: the composed scheme)")  # fmt: skip
    b.add_argument("--controllers", help="comma-separated: also the Levant scheme with each control law in place "
                   "of the hybrid law, at 1 kHz (b) and the paper rate (c), and on the UR5 (d)")  # fmt: skip
    b.set_defaults(func=_cmd_bench)

    s = sub.add_parser("sweep", help="run a study: scenario keys over grids, samples and seeds, in parallel")
    s.add_argument("study", help="a built-in study name or a study file (.toml)")
    s.add_argument("--out", help="study folder (default runs/sweep-<study>-<timestamp>)")
    _add_worker_flags(s)
    s.add_argument("--keep-series", action="store_true", help="keep each point's timeseries.parquet")
    s.add_argument("--resume", action="store_true", help="run only the points not finished in --out")
    s.add_argument("--force", action="store_true", help="write into an existing study folder, from scratch")
    s.add_argument("--quiet", action="store_true", help="no progress bar")
    s.set_defaults(func=_cmd_sweep)

    t = sub.add_parser("tune", help="tune a scenario's keys with Optuna, then check the best on held-out variants")
    t.add_argument("space", help="a space file (.toml): the scenario, the keys and ranges, the objective")
    t.add_argument("--out", help="output folder (default runs/tune-<space>-<timestamp>)")
    t.add_argument("--trials", type=_count(1), help="trials in all (default: the space file's)")
    _add_worker_flags(t)
    t.add_argument("--resume", action="store_true", help="go on with the study in --out")
    t.add_argument("--force", action="store_true", help="write into an existing folder, from scratch")
    t.add_argument("--quiet", action="store_true", help="no progress bar")
    t.set_defaults(func=_cmd_tune)

    lb = sub.add_parser(
        "leaderboard",
        help="every estimator (or control law) under every condition, tuned (mjforce tune) and checked off its path",
    )
    lb.add_argument("--rank", choices=("estimators", "controllers"), default="estimators",
                    help="rank the estimators (the hybrid law's gains tuned with each), or the control laws, each "
                    "with the Levant velocity and the force sensor and with GPI's own (entries <law>+levant, "
                    "<law>+gpi)")  # fmt: skip
    lb.add_argument("--out", help="output folder (default runs/leaderboard, or runs/controller-board with --rank "
                    "controllers); entries tuned there already are read back")  # fmt: skip
    lb.add_argument("--conditions", help="comma-separated (default all: ideal-0.1ms, 1khz, realistic, ur5-sphere, "
                    "surface-friction)")  # fmt: skip
    lb.add_argument("--entries", help="comma-separated estimators, or laws with --rank controllers (default all)")
    lb.add_argument("--trials", type=_count(1), help="trials per entry (default: the condition's, 40 or 80)")
    lb.add_argument("--workers", type=_count(1), help="local worker processes (default: every core)")
    lb.add_argument("--force", action="store_true", help="tune every entry afresh")
    lb.add_argument("--quiet", action="store_true", help="no line per entry")
    lb.set_defaults(func=_cmd_leaderboard)

    st = sub.add_parser("stability", help="the GPI scheme's loop in contact, linearised along a scenario's plan")
    st.add_argument("scenario", help="a built-in scenario name or a .toml file (gpi with hybrid)")
    st.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a key (repeatable)")
    st.add_argument("--every", type=_positive_float, default=0.5, help="seconds between the postures shown")
    st.set_defaults(func=_cmd_stability)

    ls = sub.add_parser("list", help="built-in scenarios, installed estimators and controllers")
    ls.set_defaults(func=_cmd_list)

    sh = sub.add_parser(
        "show", help="print a scenario as a TOML file with every default filled in (copy it, edit it, run it)"
    )
    sh.add_argument("scenario", help="a built-in scenario name or a .toml file")
    sh.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a key (repeatable)")
    sh.set_defaults(func=_cmd_show)
    for command in sub.choices.values():  # --debug after the command too (SUPPRESS: not unset when before it)
        command.add_argument("--debug", action="store_true", default=argparse.SUPPRESS, help="show tracebacks")
    return p


#: the subcommands, in the order --help lists them
COMMANDS = ("validate-model", "run", "compare", "bench", "sweep", "tune", "leaderboard", "stability", "list", "show")


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    """Warnings as one line each, like the errors (MuJoCo's among them)."""
    print(f"mjforce: warning: {message}", file=sys.stderr if file is None else file)


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    known = {"--debug", "--version", "-h", "--help"}
    first = next((a for a in argv if a not in known), None)
    if first is not None and first.startswith("-"):  # argparse would only say a command is missing
        print(f"mjforce: error: unknown option {first!r} (see mjforce --help)", file=sys.stderr)
        return EXIT_BAD_INPUT
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as e:  # --help (0), or a bad command line (2, said in one line by _Parser)
        return int(e.code or 0)
    if not args.debug:
        warnings.showwarning = _show_warning
    try:
        return args.func(args)
    except InputError as e:
        if args.debug:
            raise
        print(f"mjforce: error: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except OutputError as e:  # a full disk, a permission: the file named, what was written kept
        if args.debug:
            raise
        print(f"mjforce: error: {e}", file=sys.stderr)
        return EXIT_FAILED
    except BrokenPipeError:  # the output went to a pipe that closed (mjforce list | head): nothing to say
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_OK
    except KeyboardInterrupt:  # outside a run (a run catches Ctrl-C itself and writes its outputs)
        print("mjforce: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except Exception as e:
        if args.debug:
            raise
        print(f"mjforce: error: {type(e).__name__}: {e} (run with --debug for the traceback)", file=sys.stderr)
        return EXIT_FAILED


if __name__ == "__main__":
    sys.exit(main())
