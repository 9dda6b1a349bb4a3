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
import re
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

from mjforce.controllers import gains
from mjforce.engine.metrics import MIN_WINDOW_STEPS
from mjforce.errors import InputError, did_you_mean
from mjforce.plugins import registry
from mjforce.plugins.params import build_config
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


def parse_override(text: str, origin: str = "--set") -> tuple[str, Any]:
    """'a.b=1' -> ('a.b', 1); the value as TOML, or a string if it is not TOML."""
    if "=" not in text:
        raise InputError(f"{origin}: {text}: must be key=value")
    key, raw = (s.strip() for s in text.split("=", 1))
    if not key:
        raise InputError(f"{origin}: {text}: the key is empty")
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw
    except RecursionError:
        raise InputError(f"{origin}: {key}: the value is nested too deeply") from None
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


#: the plugin kinds a scenario names, and the entry-point group each is found in
PLUGIN_GROUPS = {"estimator": registry.ESTIMATORS, "observer": registry.ESTIMATORS, "controller": registry.CONTROLLERS}


def load(name_or_path: str, overrides: list[str] | tuple[str, ...] = (), origin: str = "--set") -> Scenario:
    """Read, override and check a scenario, its plugins' parameters included; InputError on the
    first problem. ``origin`` is where the overrides come from, as messages name it ("--set", a
    study's point, a tuning's space file)."""
    path = resolve(name_or_path)
    raw = read_toml(path)
    flat = {k: (v, str(path)) for k, v in _flatten(raw).items()}
    file_values = {k: v for k, (v, _) in flat.items()}
    for text in overrides:
        key, value = parse_override(text, origin)
        flat[key] = (value, origin)
    notes = [_drop_params_of_replaced_plugin(flat, kind, file_values, origin) for kind in PLUGIN_GROUPS]
    sc = check(flat, path)
    for kind in PLUGIN_GROUPS:
        if sc[f"{kind}.name"] is not None:
            plugin_config(sc, kind)  # a parameter's typo or bad value said now, not at the run
    return dataclasses.replace(sc, warnings=(*(n for n in notes if n), *sc.warnings))


def plugin_config(sc: Scenario, kind: str) -> tuple[type, Any]:
    """The plugin class the scenario names for ``kind`` ("estimator", "observer", "controller")
    and its Config from the scenario's parameters; InputError naming the file and the key."""
    try:
        cls = registry.load(PLUGIN_GROUPS[kind], sc[f"{kind}.name"])
    except ValueError as e:
        raise InputError(f"{sc.where(f'{kind}.name')}: {kind}.name: {e}") from None
    params = {k: tuple(v) if isinstance(v, list) else v for k, v in sc[f"{kind}.params"].items()}
    if kind == "controller":  # the robot's default gains (data) under the scenario's own
        params = {**gains.defaults(sc["robot.name"], sc["controller.name"]), **params}
    try:
        return cls, build_config(cls.Config, params, repr(sc[f"{kind}.name"]))
    except (ValueError, TypeError) as e:
        raise plugin_error(sc, kind, cls, e) from None


def plugin_error(sc: Scenario, kind: str, cls: type, e: Exception) -> InputError:
    """A plugin's ValueError (its message starts with the parameter's name) as an InputError
    naming the file or override and the parameter's key."""
    msg = str(e)
    unknown = re.match(r"unknown parameter '([^']+)'", msg)
    first = msg.split()[0].rstrip(":") if msg else ""
    fields = {f.name for f in dataclasses.fields(cls.Config)}
    name = unknown.group(1) if unknown else first if first in fields else ""
    key = f"{kind}.params.{name}" if name else f"{kind}.params"
    return InputError(f"{sc.where(key)}: {key}: {msg}")


def _drop_params_of_replaced_plugin(
    flat: dict[str, tuple[Any, str]], kind: str, file_values: dict[str, Any], origin: str
) -> str:
    """When an override names another plugin than the file did, the file's parameters belong
    to the file's plugin: drop them (the new one runs with its defaults and whatever the
    overrides give it) and say so once. Returns the warning, or ""."""
    name_key, table = f"{kind}.name", f"{kind}.params"
    old, (new, where) = file_values.get(name_key), flat.get(name_key, (None, ""))
    if where != origin or old is None or new == old:
        return ""
    dropped: list[str] = []
    for key, (v, w) in list(flat.items()):
        if w == origin:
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
        f"{origin}: {name_key}: {new!r} replaces the file's {old!r}; the file's {table} "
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
    """Where ``key``'s value came from: the file, or an override ("--set", a study's point)."""
    return flat[key][1] if key in flat else default


class _Said:
    """Keys with their values in a message about keys that disagree: it starts with the source
    of the first key an override set (the one that made them disagree), else the first key's
    file, and names the source of every other key that came from elsewhere."""

    def __init__(self, v: dict[str, Any], flat: dict[str, tuple[Any, str]], default: str, *keys: str) -> None:
        self.v, self.sources = v, {k: _where(flat, k, default) for k in keys}
        self.lead = next((w for w in self.sources.values() if w != default), self.sources[keys[0]])

    def __call__(self, key: str, unit: str = "") -> str:
        """'key = value unit' (as TOML writes the value), and 'in its source' if that is not the
        message's lead."""
        value = self.v[key]
        shown = str(value).lower() if isinstance(value, bool) else repr(value) if isinstance(value, str) else (
            str(value) if isinstance(value, int) else f"{value:g}")  # fmt: skip
        text = f"{key} = {shown}{' ' + unit if unit else ''}"
        return text if self.sources[key] == self.lead else f"{text} in {self.sources[key]}"

    def error(self, text: str) -> InputError:
        return InputError(f"{self.lead}: {text}")


#: the keys of the step and chirp force profiles
FORCE_PROFILE_KEYS = {
    "step": ("force.step_N", "force.step_at_s"),
    "chirp": ("force.chirp_amplitude_N", "force.chirp_f0_Hz", "force.chirp_f1_Hz", "force.chirp_start_s",
              "force.chirp_duration_s"),
}  # fmt: skip
#: each freeform surface's keys (mjforce.world.freeform)
FREEFORM_KEYS = {"wave": ("surface.level_m", "surface.amplitude_m", "surface.wavelength_m", "surface.phase_rad"),
                 "heightfield": ("surface.file", "surface.extent_m", "surface.base_m")}  # fmt: skip
#: keys that mean something for one value of another key only: {that key: {its value: the keys}}
#: the wrist sensor's keys (``sensors.force_kind = "wrist"``), and a given tool's errors
WRIST_KEYS = {
    "wrist": (
        "sensors.tool_mass_kg",
        "sensors.tool_com_m",
        "sensors.tool_inertia_kg_m2",
        "sensors.force_bias_drift_N_per_sqrt_s",
        "sensors.force_thermal_drift_N",
        "sensors.force_thermal_time_s",
        "sensors.force_sample_rate_hz",
        "sensors.tool_compensation",
    )
}
GIVEN_TOOL_KEYS = {"given": ("sensors.tool_mass_error_kg",)}
ONLY_FOR = {"surface.kind": FREEFORM_KEYS, "force.profile": FORCE_PROFILE_KEYS, "sensors.force_kind": WRIST_KEYS,
            "sensors.tool_compensation": GIVEN_TOOL_KEYS}  # fmt: skip


def _check_only_for(v: dict[str, Any], flat: dict[str, tuple[Any, str]], where: str) -> None:
    """A key of ONLY_FOR given (away from its default: `mjforce show` writes the defaults out)
    where its key's value is another: a mistake, said as one."""
    for selector, table in ONLY_FOR.items():
        chosen = v[selector]
        for value, keys in table.items():
            for key in keys if value != chosen else ():
                if key in flat and v[key] != SCHEMA[key].default:
                    raise InputError(f"{_where(flat, key, where)}: {key}: only for {selector} {value!r}, "
                                     f"not {chosen!r}")  # fmt: skip


def _check_force_profile(v: dict[str, Any], flat: dict[str, tuple[Any, str]], where: str) -> None:
    """A step or chirp profile that a contact cannot follow (a pull, a sweep past the control
    rate's Nyquist frequency or past the run's end)."""
    profile = v["force.profile"]
    if profile == "step" and v["force.value_N"] + v["force.step_N"] < 0:
        k = _Said(v, flat, where, "force.step_N", "force.value_N")
        raise k.error(f"{k('force.step_N', 'N')} after {k('force.value_N', 'N')} asks for a pull "
                      "(a contact only pushes)")  # fmt: skip
    if profile != "chirp":
        return
    if v["force.chirp_amplitude_N"] > v["force.value_N"]:
        k = _Said(v, flat, where, "force.chirp_amplitude_N", "force.value_N")
        raise k.error(f"{k('force.chirp_amplitude_N', 'N')} is more than {k('force.value_N', 'N')}: "
                      "the sweep would ask for a pull (a contact only pushes)")  # fmt: skip
    if v["force.chirp_f1_Hz"] <= v["force.chirp_f0_Hz"]:
        k = _Said(v, flat, where, "force.chirp_f1_Hz", "force.chirp_f0_Hz")
        raise k.error(f"{k('force.chirp_f1_Hz', 'Hz')} is not above {k('force.chirp_f0_Hz', 'Hz')}")
    nyquist = 0.5 / v["simulation.control_dt_s"]
    if v["force.chirp_f1_Hz"] > 0.5 * nyquist:  # a sweep sampled at fewer than 4 points a period
        k = _Said(v, flat, where, "force.chirp_f1_Hz", "simulation.control_dt_s")
        raise k.error(f"{k('force.chirp_f1_Hz', 'Hz')} is above half the Nyquist rate {nyquist:g} Hz of "
                      f"{k('simulation.control_dt_s', 's')}")  # fmt: skip
    end = v["force.chirp_start_s"] + v["force.chirp_duration_s"]
    if end > v["simulation.duration_s"]:
        k = _Said(v, flat, where, "force.chirp_duration_s", "force.chirp_start_s", "simulation.duration_s")
        raise k.error(
            f"the sweep ends at {end:g} s ({k('force.chirp_start_s', 's')}, "
            f"{k('force.chirp_duration_s', 's')}), after the run ({k('simulation.duration_s', 's')})"
        )


def _cross_checks(v: dict[str, Any], where: str, flat: dict[str, tuple[Any, str]]) -> list[str]:
    """Raise InputError on keys that contradict each other; return the warnings. Each message
    starts with the override that made keys disagree, where one did, and names every key's value."""
    notes: list[str] = []
    phys, ctrl = v["simulation.physics_dt_s"], v["simulation.control_dt_s"]
    ratio = ctrl / phys
    if abs(ratio - round(ratio)) > 1e-9 * ratio or round(ratio) < 1:
        k = _Said(v, flat, where, "simulation.control_dt_s", "simulation.physics_dt_s")
        raise k.error(
            f"{k('simulation.control_dt_s', 's')} is not a whole multiple of {k('simulation.physics_dt_s', 's')}"
        )
    for key, step_key, what in (
        ("sensors.force_bandwidth_hz", "simulation.control_dt_s", "the control period"),
        ("actuators.bandwidth_hz", "simulation.physics_dt_s", "the physics step"),
    ):
        if v[key] > 0.5 / v[step_key]:
            k = _Said(v, flat, where, key, step_key)
            raise k.error(f"{k(key, 'Hz')} is above the Nyquist rate {0.5 / v[step_key]:g} Hz of {what} it is "
                          f"discretised at ({k(step_key, 's')})")  # fmt: skip
    duration = v["simulation.duration_s"]
    if duration < ctrl:
        k = _Said(v, flat, where, "simulation.duration_s", "simulation.control_dt_s")
        raise k.error(f"{k('simulation.duration_s', 's')} is shorter than one control period "
                      f"({k('simulation.control_dt_s', 's')})")  # fmt: skip
    steps = round(duration / ctrl)
    for key in ("sensors.position_delay_steps", "sensors.force_delay_steps", "actuators.delay_steps",
                "actuators.known_delay_steps"):  # fmt: skip
        if v[key] >= steps:  # the run would end before a delayed sample or torque arrived
            k = _Said(v, flat, where, key, "simulation.duration_s")
            raise k.error(f"{k(key, 'control periods')} ({v[key] * ctrl:g} s) is as long as the whole run "
                          f"({k('simulation.duration_s', 's')})")  # fmt: skip
    if v["simulation.record_every"] > steps:
        k = _Said(v, flat, where, "simulation.record_every", "simulation.duration_s", "simulation.control_dt_s")
        raise k.error(
            f"{k('simulation.record_every', 'control steps')} is more than the run's {steps} "
            f"({k('simulation.duration_s', 's')} / {k('simulation.control_dt_s', 's')}): nothing between its ends "
            "would be recorded"
        )
    if v["simulation.contact_loss_fails"] and v["simulation.contact_loss_limit_s"] >= duration:
        k = _Said(v, flat, where, "simulation.contact_loss_limit_s", "simulation.duration_s",
                  "simulation.contact_loss_fails")  # fmt: skip
        raise k.error(f"{k('simulation.contact_loss_limit_s', 's')} is as long as the run "
                      f"({k('simulation.duration_s', 's')}): contact_loss_fails could never end it")  # fmt: skip
    window_steps = round((duration - v["simulation.t_eval_s"]) / ctrl) + 1
    if window_steps < MIN_WINDOW_STEPS:  # the metrics' rule (mjforce.engine.metrics), said before the run
        k = _Said(v, flat, where, "simulation.t_eval_s", "simulation.duration_s", "simulation.control_dt_s")
        held = "no control step" if window_steps <= 0 else f"{window_steps} control step" + "s" * (window_steps > 1)
        notes.append(
            f"{k.lead}: the metrics' window from {k('simulation.t_eval_s', 's')} to the end of the run "
            f"({k('simulation.duration_s', 's')}) holds {held} (fewer than {MIN_WINDOW_STEPS}): "
            "the metrics cover the whole run"
        )
    if v["force.profile"] == "table":
        pts = v["force.table"]
        w = f"{_where(flat, 'force.table', where)}: force.table"
        if len(pts) < 1:
            raise InputError(f"{w}: the table profile needs at least one [t_s, force_N] point")
        if any(b[0] <= a[0] for a, b in itertools.pairwise(pts)):
            raise InputError(f"{w}: times must increase")
        if any(p[1] < 0 for p in pts):
            raise InputError(f"{w}: forces must be >= 0")
    _check_only_for(v, flat, where)
    _check_force_profile(v, flat, where)
    if v["controller.force_source"] == "sensor" and not v["sensors.force_sensor"]:
        k = _Said(v, flat, where, "controller.force_source", "sensors.force_sensor")
        raise k.error(f"{k('controller.force_source')} but {k('sensors.force_sensor')}")
    if v["task.kind"] == "free" and v["controller.normal_source"] == "surface" and v["controller.name"] == "hybrid":
        k = _Said(v, flat, where, "task.kind", "controller.name", "controller.normal_source")
        raise k.error(f"{k('task.kind')} has no contact for {k('controller.name')} (its normal from "
                      f"{k('controller.normal_source')})")  # fmt: skip
    return notes
