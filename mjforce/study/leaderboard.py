"""The leaderboard (``mjforce leaderboard``): every velocity estimator, and the force sources,
under each condition the project knows, each at its best gains, checked off the tuned path;
and the controller board (``--rank controllers``): every control law with two sensings, the
Levant velocity with the force sensor and GPI's own velocity, force and normal, the law's gains
(``law_gains``) and the estimator's parameter tuned together the same way.

For each condition (a built-in scenario of the Levant scheme: its robot, surface, rates,
sensors and actuators) and each entry (an estimator, with the force and normal it is given
or makes), the estimator's own parameters and the hybrid law's Kp, Kv, Ki, kFi are tuned
together by ``mjforce tune`` (``mjforce.study.tune``): the same objective (RMS force error +
1000 x RMS position error + 0.5 x the force error's peak-to-peak), a trial that misses the
targets or loses contact penalised (``require_targets``), on the condition's path; then the
best is run on a held-out path. Each entry's space file is written beside its results, so one
row can be tuned again by hand (``mjforce tune DIR/<condition>/<entry>/space.toml``).

Outputs in DIR: one tune folder per condition and entry, and leaderboard.csv and
leaderboard.md (a table per condition, best held-out objective first). An entry already
tuned in DIR is read back, not tuned again (``--force`` tunes everything afresh).
"""

from __future__ import annotations

import csv
import json
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mjforce.errors import InputError
from mjforce.study.study import _literal

#: surface-variant's circle and path: the planar arm's held-out case
PLANAR_HELD_OUT = {"surface.centre": [0.35, -0.05], "surface.radius": 0.15, "task.start": [0.26, 0.07],
                   "task.end": [0.44, 0.07]}  # fmt: skip
_Z = 0.2118033988749895  # the UR5 scenes' sphere: centre z 0.1 m + sqrt(0.15^2 - 0.1^2)
PLANAR_GAINS = {
    "controller.params.kFi": {"log": [0.1, 20.0]},
    "controller.params.Kv": {"range": [0.3, 20.0]},
    "controller.params.Kp": {"log": [200.0, 5000.0]},
    "controller.params.Ki": {"log": [100.0, 5000.0]},
}
UR5_GAINS = {
    "controller.params.kFi": {"log": [0.5, 50.0]},
    "controller.params.Kv": {"range": [1.0, 30.0]},
    "controller.params.Kp": {"log": [300.0, 10000.0]},
    "controller.params.Ki": {"log": [300.0, 20000.0]},
}
OBJECTIVE = {"rms_force_error_N": 1.0, "rms_position_error_m": 1000.0, "force_error_peak_to_peak_N": 0.5}
#: the metrics each row reports, tuned and held out
REPORTED = ("rms_velocity_error_rad_s", "rms_force_error_N", "rms_position_error_m", "force_error_peak_to_peak_N",
            "rms_force_estimate_error_N", "rms_observer_force_error_N", "meets_targets")  # fmt: skip


@dataclass(frozen=True)
class Condition:
    """One condition: the Levant scheme's built-in that sets it, what the GPI scheme changes
    there, the held-out path, the trials and the gains' ranges."""

    name: str
    scenario: str
    about: str
    held_out: dict[str, Any]
    trials: int
    gains: dict[str, Any]
    gpi: dict[str, Any] = field(default_factory=dict)
    robot: str | None = None  #: the robot's name (robot.name; None: the planar arm), for a law's gains


CONDITIONS = {
    c.name: c
    for c in (
        Condition("ideal-0.1ms", "paper-levant", "ideal sensors, control = physics = 0.1 ms", PLANAR_HELD_OUT, 40,
                  PLANAR_GAINS, {"estimator.params.initial_normal": [-0.8, 0.6]}),
        Condition("1khz", "paper-levant-1khz", "ideal sensors, 1 kHz control", PLANAR_HELD_OUT, 80, PLANAR_GAINS,
                  {"estimator.params.initial_normal": [-0.8, 0.6]}),
        Condition("realistic", "realistic-levant", "1 kHz, 2^17-count encoders, a noisy force sensor, a one-period "
                  "actuator delay", PLANAR_HELD_OUT, 80, PLANAR_GAINS,
                  {"estimator.params.initial_normal": [-0.8, 0.6]}),
        Condition("ur5-sphere", "ur5-sphere-levant", "the UR5 on a sphere, 0.1 ms",
                  {"task.start": [0.4, 0.1, _Z], "task.end": [0.6, 0.1, _Z]}, 40, UR5_GAINS,
                  {"estimator.params.initial_normal": [0.0, -0.6666666666666667, 0.74535599249993]}, "ur5"),
        Condition("surface-friction", "paper-levant-friction", "surface friction mu = 0.3, 0.1 ms", PLANAR_HELD_OUT,
                  40, PLANAR_GAINS, {"estimator.params.initial_normal": [-0.8, 0.6],
                                     "estimator.params.friction_aware": True}),
    )
}  # fmt: skip


@dataclass(frozen=True)
class Entry:
    """One row: the estimator (and observer) with its fixed overrides and its tuned keys."""

    name: str
    about: str
    set: dict[str, Any]
    params: dict[str, Any]
    gpi: bool = False  #: takes the condition's GPI settings (its own force and normal)
    law: str | None = None  #: a controller board's row: this law's gains are tuned (not the hybrid law's)


_NO_SENSOR = {"sensors.force_sensor": False}
ENTRIES = {
    e.name: e
    for e in (
        Entry("levant", "Levant, explicit (proper)", {"estimator.name": "levant", "estimator.params": {"order": 3}},
              {"estimator.params.lipschitz": {"log": [0.01, 1e8]}}),
        Entry("levant-current", "Levant, explicit (proper), on the current sample",
              {"estimator.name": "levant", "estimator.params": {"order": 3, "sample": "current"}},
              {"estimator.params.lipschitz": {"log": [0.01, 1e8]}}),
        Entry("levant-filtering", "Levant's filtering differentiator", {"estimator.name": "levant-filtering",
              "estimator.params": {"order": 3}}, {"estimator.params.lipschitz": {"log": [0.01, 1e8]},
                                                  "estimator.params.filtering_order": [1, 2, 3]}),
        Entry("levant-filtering-current", "Levant's filtering differentiator, on the current sample",
              {"estimator.name": "levant-filtering", "estimator.params": {"order": 3, "sample": "current"}},
              {"estimator.params.lipschitz": {"log": [0.01, 1e8]}, "estimator.params.filtering_order": [1, 2, 3]}),
        Entry("levant-implicit", "Levant, implicit Euler", {"estimator.name": "levant-implicit",
              "estimator.params": {"order": 3}}, {"estimator.params.lipschitz": {"log": [1.0, 1e8]},
                                                  "estimator.params.filtering_order": [0, 1, 2]}),
        Entry("kalman", "Kalman filter (white jerk)", {"estimator.name": "kalman", "estimator.params": {}},
              {"estimator.params.spectral_density": {"log": [1.0, 1e9]}}),
        Entry("dirty-derivative", "dirty derivative", {"estimator.name": "dirty-derivative", "estimator.params": {}},
              {"estimator.params.cutoff_hz": {"log": [1.0, 1000.0]}}),
        Entry("finite-difference", "finite difference", {"estimator.name": "finite-difference",
                                                         "estimator.params": {}}, {}),
        Entry("gpi", "GPI observer: velocity, its own force and normal (no force sensor, surface unknown)",
              {"estimator.name": "gpi", "estimator.params": {}, "controller.force_source": "estimator",
               "controller.normal_source": "estimator", **_NO_SENSOR},
              {"estimator.params.Lambda": {"log": [10.0, 2000.0]}}, gpi=True),
        Entry("levant-implicit+momentum", "implicit Levant's velocity, the momentum observer's force (no force sensor)",
              {"estimator.name": "levant-implicit", "estimator.params": {"order": 3}, "observer.name": "momentum",
               "controller.force_source": "observer", **_NO_SENSOR},
              {"estimator.params.lipschitz": {"log": [1.0, 1e8]}, "observer.params.gain": {"log": [5.0, 500.0]}}),
    )
}  # fmt: skip


#: the laws the controller board ranks (controller names), with the two sensings each is given
LAWS = ("hybrid", "impedance", "admittance", "parallel", "osc-hybrid", "explicit-force")
_SENSING = {
    "levant": ("the Levant velocity and the force sensor", {"estimator.name": "levant",
               "estimator.params": {"order": 3}}, {"estimator.params.lipschitz": {"log": [0.01, 1e8]}}, False),
    "gpi": ("GPI's velocity, force and normal (no force sensor, surface unknown)", {"estimator.name": "gpi",
            "estimator.params": {}, "controller.force_source": "estimator", "controller.normal_source": "estimator",
            **_NO_SENSOR}, {"estimator.params.Lambda": {"log": [10.0, 2000.0]}}, True),
}  # fmt: skip
CONTROLLER_ENTRIES = {
    f"{law}+{sensing}": Entry(f"{law}+{sensing}", f"{law}, {about}", {**fixed, "controller.name": law,
                              "controller.params": {}}, params, gpi, law)
    for law in LAWS
    for sensing, (about, fixed, params, gpi) in _SENSING.items()
}  # fmt: skip
#: a law's parameters the board does not tune: the null space's hold, the admittance's form, switches
_NOT_TUNED = {"K_null", "D_null", "outer_period_s", "feedforward", "M_a", "K_a"}


def law_gains(law: str, robot: str | None) -> dict[str, Any]:
    """The ranges a law's gains are tuned over: a decade each side of its default on the robot
    (controllers/gains.toml, else the Config's), one number for every joint; kP_f over [0, 0.9]
    (1 would make the rigid contact's one-period-late loop marginal); the hybrid law's as the
    estimator board's."""
    import dataclasses

    from mjforce.controllers import gains
    from mjforce.plugins import registry

    if law == "hybrid":
        return UR5_GAINS if robot == "ur5" else PLANAR_GAINS
    cls = registry.load(registry.CONTROLLERS, law)
    base = {f.name: f.default for f in dataclasses.fields(cls.Config)} | gains.defaults(robot, law)
    out: dict[str, Any] = {}
    for key, v in base.items():
        if key in _NOT_TUNED or isinstance(v, (bool, str)):  # switches and choices (null_space) are not gains
            continue
        v = float(v[0] if isinstance(v, tuple) else v)
        if key == "kP_f":
            out[f"controller.params.{key}"] = {"range": [0.0, 0.9]}
        elif v > 0:
            out[f"controller.params.{key}"] = {"log": [v / 10.0, v * 10.0]}
    return out


def space_toml(condition: Condition, entry: Entry, trials: int | None = None) -> str:
    """The entry's space file under the condition (``mjforce tune``'s format)."""
    fixed = dict(entry.set)
    gains = condition.gains if entry.law is None else law_gains(entry.law, condition.robot)
    if entry.gpi:
        params = dict(fixed.get("estimator.params", {}))
        for key, value in condition.gpi.items():
            params[key.removeprefix("estimator.params.")] = value
        fixed["estimator.params"] = params
    lines = [
        f"# mjforce leaderboard: {entry.name} ({entry.about}) under {condition.name} ({condition.about})",
        f"scenario = {_literal(condition.scenario)}",
        f"trials = {trials or condition.trials}",
        'sampler = "tpe"',
        "seed = 0",
        "require_targets = true",
        "[set]",
        *(f"{_literal(k)} = {_literal(v)}" for k, v in fixed.items()),
        "[params]",
        *(f"{_literal(k)} = {_literal(v)}" for k, v in {**_for(entry.params, condition), **gains}.items()),
        "[objective]",
        *(f"{k} = {_literal(w)}" for k, w in OBJECTIVE.items()),
        "[[validate]]",
        *(f"{_literal(k)} = {_literal(v)}" for k, v in condition.held_out.items()),
    ]
    return "\n".join(lines) + "\n"


def _for(params: dict[str, Any], condition: Condition) -> dict[str, Any]:
    """The entry's ranges at this condition's rate: a filter's cutoff below 0.4 x the control rate
    (the condition's scenario's)."""
    from mjforce.scenario.scenario import load

    out = dict(params)
    control_hz = None
    for key, spec in params.items():
        if key.endswith("cutoff_hz") and isinstance(spec, dict) and "log" in spec:
            lo, hi = spec["log"]
            control_hz = control_hz or 1.0 / load(condition.scenario)["simulation.control_dt_s"]
            out[key] = {"log": [lo, min(hi, 0.4 * control_hz)]}
    return out


def pick(kind: str, names: list[str] | None, known: dict[str, Any]) -> list[str]:
    """The names asked for (all if none), each one known; InputError naming the first that is not."""
    if not names:
        return list(known)
    for n in names:
        if n not in known:
            raise InputError(f"--{kind}: unknown {kind[:-1]} {n!r}; known: {', '.join(known)}")
    return names


def _row(condition: Condition, entry: Entry, folder: Path, info: dict[str, Any]) -> dict[str, Any]:
    """One row of the leaderboard from an entry's tune folder."""
    with open(folder / "validate.csv") as f:
        cases = {r["case"]: r for r in csv.DictReader(f)}
    with open(folder / "trials.csv") as f:
        trials = list(csv.DictReader(f))
    row: dict[str, Any] = {"condition": condition.name, "entry": entry.name}
    for case, tag in (("tuned", "tuned"), ("validate[0]", "held_out")):
        metrics = json.loads((folder / "validate" / case / "metrics.json").read_text())
        row["sample"] = metrics.get("estimator_sample")  # the estimate at t_k from q(t_k), or only before
        row[f"objective_{tag}"] = float(cases[case]["objective"])
        for key in REPORTED:
            row[f"{key}_{tag}"] = metrics.get(key)
    row["trials"] = len(trials)
    row["trials_not_penalised"] = sum(1 for t in trials if t.get("state") == "COMPLETE" and not t.get("penalised"))
    row["tuning_s"] = round(info["seconds"], 1)
    row["best"] = json.dumps(info["best"])
    return row


def run(
    out: Path,
    conditions: list[str],
    entries: list[str],
    workers: int,
    trials: int | None = None,
    force: bool = False,
    say: Callable[[str], None] = print,
    stop: Callable[[], bool] | None = None,
    table: dict[str, Entry] = ENTRIES,
) -> list[dict[str, Any]]:
    """Tune every entry of ``table`` (ENTRIES, or CONTROLLER_ENTRIES) under every condition into out
    (module docstring); the rows."""
    from mjforce.study import tune

    rows = []
    for c in conditions:
        for e in entries:
            condition, entry = CONDITIONS[c], table[e]
            folder = out / c / e
            done = folder / "leaderboard-entry.json"
            if done.is_file() and not force:
                say(f"{c} / {e}: tuned already, read back")
            else:
                folder.mkdir(parents=True, exist_ok=True)
                space = folder / "space.toml"
                space.write_text(space_toml(condition, entry, trials))
                sp = tune.load(space)
                t0 = time.perf_counter()
                study = tune.tune(sp, folder / "tune", workers, None, False, True, stop=stop)
                if stop is not None and stop():
                    break
                line = tune.finish(sp, study, folder / "tune")
                seconds = time.perf_counter() - t0
                best = dict(study.best_trial.params) if tune._complete(study) else {}
                done.write_text(json.dumps({"summary": line, "seconds": seconds, "best": best}, indent=1))
                say(f"{c} / {e}: {line}")
            info = json.loads(done.read_text())
            rows.append(_row(condition, entry, folder / "tune", info))
        if stop is not None and stop():
            break
    write(rows, out, "controller board" if table is CONTROLLER_ENTRIES else "leaderboard")
    return rows


def _fmt(v: Any, scale: float = 1.0, digits: int = 3) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "n/a"
    if isinstance(v, bool):
        return "yes" if v else "no"
    return f"{v * scale:.{digits}g}"


#: an objective above this is a penalised run (the tuner's default penalty is 1000)
MISSED = 100.0


def summary(rows: list[dict[str, Any]]) -> list[str]:
    """One table, entries by conditions: the objective tuned / held out, the best held-out
    objective of each condition in bold, "missed" where a run missed the targets."""
    conds = list(dict.fromkeys(r["condition"] for r in rows))
    entries = list(dict.fromkeys(r["entry"] for r in rows))
    cell = {(r["condition"], r["entry"]): r for r in rows}
    best = {c: min((cell[c, e]["objective_held_out"], e) for e in entries if (c, e) in cell)[1] for c in conds}

    def obj(v: float) -> str:
        return "missed" if v > MISSED else f"{v:.3g}"

    sample = {r["entry"]: r.get("sample") or "?" for r in rows}
    out = ["| entry | sample | " + " | ".join(conds) + " |", "|---|---|" + "---|" * len(conds)]
    for e in entries:
        cells = []
        for c in conds:
            r = cell.get((c, e))
            text = "-" if r is None else f"{obj(r['objective_tuned'])} / {obj(r['objective_held_out'])}"
            cells.append(f"**{text}**" if r is not None and best[c] == e else text)
        out.append(f"| {e} | {sample[e]} | " + " | ".join(cells) + " |")
    return out


def write(rows: list[dict[str, Any]], out: Path, title: str = "leaderboard") -> None:
    """leaderboard.csv (every figure) and leaderboard.md (a table per condition)."""
    if not rows:
        return
    keys = list(rows[0])
    with open(out / "leaderboard.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys)
        w.writeheader()
        w.writerows(rows)
    md = [f"# mjforce {title}", "",
          "Tuned on the condition's path / run on the held-out path (`mjforce leaderboard`; "
          "mjforce/study/leaderboard.py). Objective: RMS force error + 1000 x RMS position error + 0.5 x "
          "force error peak-to-peak, a trial missing the targets penalised. Sample: which position sample the "
          "velocity estimate at t_k is made with (current: q(t_k); previous: only those before t_k).", "",
          *summary(rows), ""]  # fmt: skip
    for c in dict.fromkeys(r["condition"] for r in rows):
        cond = CONDITIONS[c]
        md += [f"## {c}: {cond.about} (`{cond.scenario}`)", "",
               "| entry | objective | RMS velocity error [rad/s] | RMS force error [N] | RMS position error [mm] "
               "| force error p-p [N] | force estimate error [N] | meets targets | trials not penalised | tuning [s] |",
               "|---|---|---|---|---|---|---|---|---|---|"]  # fmt: skip
        ranked = sorted((r for r in rows if r["condition"] == c), key=lambda r: r["objective_held_out"])
        for r in ranked:

            def pair(key: str, scale: float = 1.0, r: dict[str, Any] = r) -> str:
                return f"{_fmt(r[f'{key}_tuned'], scale)} / {_fmt(r[f'{key}_held_out'], scale)}"

            estimate = r["rms_force_estimate_error_N_tuned"]
            estimate = estimate if estimate is not None else r["rms_observer_force_error_N_tuned"]
            md.append(
                f"| {r['entry']} | {pair('objective')} | {_fmt(r['rms_velocity_error_rad_s_tuned'])} "
                f"| {pair('rms_force_error_N')} | {pair('rms_position_error_m', 1e3)} "
                f"| {pair('force_error_peak_to_peak_N')} | {_fmt(estimate)} | {pair('meets_targets')} "
                f"| {r['trials_not_penalised']} / {r['trials']} | {r['tuning_s']:.0f} |"
            )
        md.append("")
    (out / "leaderboard.md").write_text("\n".join(md))
