"""Scenario files: one TOML file describes a whole run, and is checked before it starts.

A scenario names the model, the surface, friction, rates, the task and its
force profile, the sensors, the estimator and controller (by their
entry-point names, never by code) with their parameters, where the
controller's force and normal come from, the seed and the outputs. Every key,
its type, default and unit is in ``SCHEMA`` (``mjforce.scenario.schema``); docs/reference.md lists them too.

Overrides (``--set key=value``) use the same dotted keys; the value is read
as a TOML value (``--set controller.params.Kp=[1000,1000]``), or as a string
if it is not one.

Every problem is an ``InputError`` with one line that names the file (or
``--set``), the dotted key and what is wrong.
"""

from __future__ import annotations

import dataclasses
import difflib
import itertools
import math
import os
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

from mjforce.engine.metrics import MIN_WINDOW_STEPS
from mjforce.errors import InputError, did_you_mean
from mjforce.scenario.schema import SCHEMA, Field, coerce

_BUILT_IN = "mjforce.scenario.built_in"


def _flatten(d: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict) and SCHEMA.get(key, Field("x")).kind != "table":
            out.update(_flatten(v, key + "."))
        else:
            out[key] = v
    return out


#: the plugins' parameter tables
PLUGIN_TABLES = ("estimator.params", "observer.params", "controller.params")


def _plugin_params_key(key: str) -> str | None:
    """'estimator.params' for 'estimator.params.Lambda', else None."""
    for table in PLUGIN_TABLES:
        if key.startswith(table + "."):
            return table
    return None


def _suggest(key: str) -> str:
    close = difflib.get_close_matches(key, list(SCHEMA), n=1, cutoff=0.6)
    return f" (did you mean {close[0]!r}?)" if close else ""


def parse_override(text: str) -> tuple[str, Any]:
    """'a.b=1' -> ('a.b', 1); the value as TOML, or a string if it is not TOML."""
    if "=" not in text:
        raise InputError(f"--set: {text}: must be key=value")
    key, raw = (s.strip() for s in text.split("=", 1))
    if not key:
        raise InputError(f"--set: {text}: the key is empty")
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw
    except RecursionError:
        raise InputError(f"--set: {key}: the value is nested too deeply") from None
    return key, value


@dataclass(frozen=True)
class Scenario:
    """A checked scenario: ``values`` holds every key of ``SCHEMA`` (defaults filled in)."""

    name: str
    source: Path | None
    values: dict[str, Any]
    origins: dict[str, str] = field(default_factory=dict)  #: key -> the file, or "--set"
    warnings: tuple[str, ...] = ()  #: said once to the user before the run (e.g. dropped parameters)

    def __getitem__(self, key: str) -> Any:
        return self.values[key]

    def where(self, key: str) -> str:
        """Where the key's value came from, for error messages: the file or the override."""
        return self.origins.get(key, str(self.source) if self.source else "scenario")

    def model_path(self) -> Path:
        from mjforce.world.model import MODELS_DIR

        f = Path(self["model.file"])
        candidates = [f] if f.is_absolute() else []
        if self.source is not None and not f.is_absolute():
            candidates.append(self.source.parent / f)
        candidates.append(MODELS_DIR / f)
        for c in candidates:
            if c.is_file():
                return c
        return candidates[0]


def built_ins(package: str = _BUILT_IN) -> list[str]:
    """The names of the .toml files a package ships (built-in scenarios, or studies)."""
    return sorted(p.name[:-5] for p in resources.files(package).iterdir() if p.name.endswith(".toml"))


def built_in_names() -> list[str]:
    return built_ins(_BUILT_IN)


def resolve_file(name_or_path: str, package: str = _BUILT_IN, what: str = "scenario") -> Path:
    """A built-in name (a .toml file of ``package``) or a .toml path -> the file; InputError
    saying why a path is not one (a folder, a dangling link, not a regular file, missing)."""
    p = Path(name_or_path)
    names = built_ins(package)
    if name_or_path in names and p.suffix != ".toml" and os.sep not in name_or_path:
        # a built-in's name is the built-in, even where the working folder has a file or
        # folder of that name (a run's output folder is often named for its scenario)
        return Path(str(resources.files(package) / f"{name_or_path}.toml"))
    if p.suffix == ".toml" or p.exists() or p.is_symlink():
        if p.is_dir():
            raise InputError(f"{p}: is a folder, not a {what} file")
        if p.is_symlink() and not p.exists():
            raise InputError(f"{p}: a symbolic link to {os.readlink(p)}, which does not resolve to a file")
        if p.exists() and not p.is_file():
            raise InputError(f"{p}: not a regular file")
        if not p.is_file():
            raise InputError(f"{p}: {what} file not found")
        return p
    hint = did_you_mean(name_or_path, names)
    raise InputError(f"{name_or_path}: not a {what} file nor a built-in {what}{hint} ({', '.join(names)})")


def resolve(name_or_path: str) -> Path:
    """A built-in scenario name or a .toml path -> the file."""
    return resolve_file(name_or_path)


def read_toml(path: Path) -> dict[str, Any]:
    """A TOML file's tables; InputError (the file, the line) on a syntax or reading problem."""
    try:
        return tomllib.loads(path.read_text(encoding="utf-8-sig"))  # a BOM is not an error
    except tomllib.TOMLDecodeError as e:
        raise InputError(f"{path}: TOML syntax error: {e}") from None
    except RecursionError:
        raise InputError(f"{path}: its tables or arrays are nested too deeply") from None
    except (OSError, UnicodeDecodeError) as e:
        raise InputError(f"{path}: cannot read it: {e}") from None


def load(name_or_path: str, overrides: list[str] | tuple[str, ...] = ()) -> Scenario:
    """Read, override and check a scenario; InputError on the first problem."""
    path = resolve(name_or_path)
    raw = read_toml(path)
    flat = {k: (v, str(path)) for k, v in _flatten(raw).items()}
    file_values = {k: v for k, (v, _) in flat.items()}
    for text in overrides:
        key, value = parse_override(text)
        flat[key] = (value, "--set")
    kinds = ("estimator", "observer", "controller")
    notes = [_drop_params_of_replaced_plugin(flat, kind, file_values) for kind in kinds]
    sc = check(flat, path)
    return dataclasses.replace(sc, warnings=(*(n for n in notes if n), *sc.warnings))


def _drop_params_of_replaced_plugin(flat: dict[str, tuple[Any, str]], kind: str, file_values: dict[str, Any]) -> str:
    """When --set names another plugin than the file did, the file's parameters belong to the
    file's plugin: drop them (the new one runs with its defaults and whatever --set gives it)
    and say so once. Returns the warning, or ""."""
    name_key, table = f"{kind}.name", f"{kind}.params"
    old, (new, where) = file_values.get(name_key), flat.get(name_key, (None, ""))
    if where != "--set" or old is None or new == old:
        return ""
    dropped: list[str] = []
    for key, (v, w) in list(flat.items()):
        if w == "--set":
            continue
        if key == table and isinstance(v, dict):
            dropped.extend(v)
            del flat[key]
        elif key.startswith(table + "."):
            dropped.append(key[len(table) + 1 :])
            del flat[key]
    if not dropped:
        return ""
    return (
        f"--set: {name_key}: {new!r} replaces the file's {old!r}; the file's {table} "
        f"({', '.join(sorted(dropped))}) belong to {old!r} and are not used"
    )


def check(flat: dict[str, tuple[Any, str]], path: Path | None) -> Scenario:
    """Validate flat {dotted key: (value, where)} against SCHEMA."""
    values: dict[str, Any] = {}
    params: dict[str, dict[str, Any]] = {table: {} for table in PLUGIN_TABLES}
    for key, (v, where) in flat.items():
        table = _plugin_params_key(key)
        if table is not None:
            params[table][key[len(table) + 1 :]] = (v, where)
            continue
        if key not in SCHEMA:
            shown = key if len(key) <= 80 else key[:77] + "..."
            raise InputError(f"{where}: {shown}: unknown key{_suggest(key)}")
        value, problem = coerce(SCHEMA[key].kind, v)
        if not problem and SCHEMA[key].check is not None:
            problem = SCHEMA[key].check(value)
        if problem:
            raise InputError(f"{where}: {key}: {problem}")
        if SCHEMA[key].kind == "table":
            for name, pv in value.items():
                params[key][name] = (pv, where)
            continue
        values[key] = value
    where_file = str(path) if path else "scenario"
    for key, spec in SCHEMA.items():
        if key in values or spec.kind == "table":
            continue
        if spec.required:
            raise InputError(f"{where_file}: {key}: missing (required)")
        values[key] = spec.default
    for table, entries in params.items():
        for name, (v, where) in entries.items():
            if isinstance(v, float) and not math.isfinite(v):
                raise InputError(f"{where}: {table}.{name}: must be finite, got {v!r}")
        values[table] = {name: v for name, (v, _) in entries.items()}
    notes = _cross_checks(values, where_file, flat)
    values["name"] = values["name"] or (path.stem if path else "scenario")
    origins = {key: where for key, (_, where) in flat.items()}
    origins.update({f"{table}.{name}": w for table, entries in params.items() for name, (_, w) in entries.items()})
    return Scenario(name=values["name"], source=path, values=values, origins=origins, warnings=tuple(notes))


def _where(flat: dict[str, tuple[Any, str]], key: str, default: str) -> str:
    return flat[key][1] if key in flat else default


def _cross_checks(v: dict[str, Any], where: str, flat: dict[str, tuple[Any, str]]) -> list[str]:
    """Raise InputError on keys that contradict each other; return the warnings."""
    notes: list[str] = []
    phys, ctrl = v["simulation.physics_dt_s"], v["simulation.control_dt_s"]
    ratio = ctrl / phys
    if abs(ratio - round(ratio)) > 1e-9 * ratio or round(ratio) < 1:
        w = _where(flat, "simulation.control_dt_s", where)
        raise InputError(
            f"{w}: simulation.control_dt_s: {ctrl:g} s is not a whole multiple of simulation.physics_dt_s = {phys:g} s"
        )
    for key, step, what in (
        ("sensors.force_bandwidth_hz", ctrl, "the control period"),
        ("actuators.bandwidth_hz", phys, "the physics step"),
    ):
        if v[key] > 0.5 / step:
            w = _where(flat, key, where)
            raise InputError(
                f"{w}: {key}: {v[key]:g} Hz is above the Nyquist rate {0.5 / step:g} Hz of {what} it is discretised at"
            )
    if v["simulation.duration_s"] < ctrl:
        w = _where(flat, "simulation.duration_s", where)
        raise InputError(f"{w}: simulation.duration_s: shorter than one control period")
    steps = round(v["simulation.duration_s"] / ctrl)
    for key in ("sensors.position_delay_steps", "sensors.force_delay_steps", "actuators.delay_steps"):
        if v[key] >= steps:  # the run would end before a delayed sample or torque arrived
            w = _where(flat, key, where)
            raise InputError(
                f"{w}: {key}: {v[key]} control periods ({v[key] * ctrl:g} s) is as long as the whole run "
                f"(simulation.duration_s = {v['simulation.duration_s']:g} s)"
            )
    if v["simulation.record_every"] > steps:
        w = _where(flat, "simulation.record_every", where)
        raise InputError(
            f"{w}: simulation.record_every: {v['simulation.record_every']} control steps is more than the run's "
            f"{steps} (simulation.duration_s / simulation.control_dt_s): nothing between its ends would be recorded"
        )
    if v["simulation.contact_loss_fails"] and v["simulation.contact_loss_limit_s"] >= v["simulation.duration_s"]:
        w = _where(flat, "simulation.contact_loss_limit_s", where)
        raise InputError(
            f"{w}: simulation.contact_loss_limit_s: {v['simulation.contact_loss_limit_s']:g} s is as long as the "
            f"run (simulation.duration_s = {v['simulation.duration_s']:g} s): contact_loss_fails could never end it"
        )
    window_steps = round((v["simulation.duration_s"] - v["simulation.t_eval_s"]) / ctrl) + 1
    if window_steps < MIN_WINDOW_STEPS:  # the metrics' rule (mjforce.engine.metrics), said before the run
        w = _where(flat, "simulation.t_eval_s", where)
        held = "no control step" if window_steps <= 0 else f"{window_steps} control step" + "s" * (window_steps > 1)
        notes.append(
            f"{w}: simulation.t_eval_s: the window from {v['simulation.t_eval_s']:g} s to the end of the run "
            f"({v['simulation.duration_s']:g} s) holds {held}, fewer than {MIN_WINDOW_STEPS}: "
            "the metrics cover the whole run"
        )
    if v["force.profile"] == "table":
        pts = v["force.table"]
        w = _where(flat, "force.table", where)
        if len(pts) < 1:
            raise InputError(f"{w}: force.table: the table profile needs at least one [t_s, force_N] point")
        if any(b[0] <= a[0] for a, b in itertools.pairwise(pts)):
            raise InputError(f"{w}: force.table: times must increase")
        if any(p[1] < 0 for p in pts):
            raise InputError(f"{w}: force.table: forces must be >= 0")
    if v["controller.force_source"] == "sensor" and not v["sensors.force_sensor"]:
        w = _where(flat, "controller.force_source", where)
        raise InputError(f"{w}: controller.force_source: 'sensor' but sensors.force_sensor is false")
    if v["task.kind"] == "free" and v["controller.normal_source"] == "surface" and v["controller.name"] == "hybrid":
        w = _where(flat, "task.kind", where)
        raise InputError(f"{w}: task.kind: a free-motion task has no contact for the hybrid controller")
    return notes
