"""Scenario files: one TOML file describes a whole run, and is checked before it starts.

A scenario names the model, the surface, friction, rates, the task and its
force profile, the sensors, the estimator and controller (by their
entry-point names, never by code) with their parameters, where the
controller's force and normal come from, the seed and the outputs. Every key,
its type, default and unit is in ``SCHEMA`` below; docs/reference.md lists them too.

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
from collections.abc import Callable
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

from mjforce.engine.config import FORCE_SOURCES, LOOPS, NORMAL_SOURCES
from mjforce.engine.metrics import MIN_WINDOW_STEPS
from mjforce.errors import InputError, did_you_mean
from mjforce.instruments.sensors import NOISES
from mjforce.world.contact import CONES

_BUILT_IN = "mjforce.scenario.built_in"


@dataclass(frozen=True)
class Field:
    """One key: its kind, default (None = required or taken from the model) and check."""

    kind: str  # "str", "int", "float", "bool", "vec2", "vec3", "vec" (2 or 3), "floats", "numbers" (one or a
    # list), "table", "points"
    default: Any = None
    check: Callable[[Any], str] | None = None  # returns "" or what is wrong
    required: bool = False
    help: str = ""


def _positive(v: Any) -> str:
    return "" if v > 0 else "must be > 0"


def _nonneg(v: Any) -> str:
    return "" if v >= 0 else "must be >= 0"


def _one_of(*options: str) -> Callable[[Any], str]:
    def check(v: Any) -> str:
        return "" if v in options else f"must be one of {', '.join(map(repr, options))}"

    return check


def _all_nonneg(v: list[float]) -> str:
    return "" if all(x >= 0 for x in v) else "every entry must be >= 0"


def _all_positive(v: list[float]) -> str:
    return "" if all(x > 0 for x in v) else "every entry must be > 0"


def _at_least(bound: float) -> Callable[[Any], str]:
    def check(v: Any) -> str:
        return "" if v >= bound else f"must be >= {bound:g}"

    return check


def _open_unit(v: Any) -> str:
    return "" if 0 < v < 1 else "must be > 0 and < 1"


def _at_most(bound: float) -> Callable[[Any], str]:
    def check(v: Any) -> str:
        return "" if 0 < v <= bound else f"must be > 0 and <= {bound:g}"

    return check


#: a run's name becomes a folder and a Rerun entity path: one plain path component
_NAME = re.compile(r"[^\W][\w.\-]{0,99}")


def _name(v: str) -> str:
    if _NAME.fullmatch(v) and v not in (".", ".."):
        return ""
    return f"must be 1 to 100 letters, digits, '-', '_' or '.', not starting with '.' or '-', got {v[:40]!r}" + (
        "..." if len(v) > 40 else ""
    )


#: the largest magnitude of a number in a scenario: beyond it the squares the metrics take overflow
MAX_MAGNITUDE = 1e12


SURFACES = ("circle", "plane", "sphere", "cylinder")

SCHEMA: dict[str, Field] = {
    "name": Field("str", None, _name, help="scenario name (default: the file name)"),
    "description": Field("str", ""),
    "seed": Field("int", 0, _nonneg, help="seed of the sensor-noise generator"),
    "model.file": Field("str", "two_link_surface.xml", help="MJCF file, relative to the scenario or models/"),
    "robot.name": Field(
        "str",
        None,
        help="a robot for a 3-D surface: an example-robot-data name (e.g. ur5), a .urdf or an MJCF .xml file "
        "(relative to the scenario); unset: the planar arm of model.file",
    ),
    "robot.tool_link": Field("str", None, help="the link that carries the tool tip (URDF robots)"),
    "robot.tool_offset": Field("vec3", (0.0, 0.0, 0.0), help="the tip's position in the tool link's frame, m"),
    "robot.tip_radius": Field("float", 0.005, _positive, help="the tip sphere's radius, m"),
    "model.joint_damping": Field("floats", None, _all_nonneg, help="viscous friction per joint, N m s/rad"),
    "model.joint_coulomb": Field("floats", None, _all_nonneg, help="Coulomb friction per joint, N m"),
    # what a run must meet to count as meeting the targets (metrics.json's meets_targets)
    "targets.rms_force_error_N": Field("float", 2.0, _positive, help="RMS force error bound, N"),
    "targets.rms_position_error_m": Field("float", 1e-3, _positive, help="RMS position error bound, m"),
    "targets.contact_lost_s": Field("float", 0.0, _nonneg, help="time out of contact allowed after 0.1 s, s"),
    # the surface the plan, the IK and the known normal assume (mjforce.world.surface_error)
    "surface_error.offset_m": Field("float", 0.0, help="the assumed surface moved along its normal, m (> 0: outside)"),
    "surface_error.radius_scale": Field("float", 1.0, _positive, help="the assumed surface's radius factor"),
    "surface_error.tilt_deg": Field("float", 0.0, help="the assumed surface turned about the start point, deg"),
    # what the model-based plugins' model gets wrong (mjforce.world.model_error)
    "model_error.payload_kg": Field(
        "float", 0.0, _nonneg, help="a payload the truth carries at the tool and the model does not know, kg"
    ),
    "model_error.payload_offset_m": Field("vec3", (0.0, 0.0, 0.0), help="the payload from the tip point, tip axes, m"),
    "model_error.mass_scale": Field("numbers", [1.0], _all_positive, help="each link's mass factor, one or per link"),
    "model_error.inertia_scale": Field(
        "numbers", [1.0], _all_nonneg, help="each link's rotational inertia factor, one or per link"
    ),
    "model_error.com_offset_m": Field("vec3", (0.0, 0.0, 0.0), help="each link's centre of mass moved, link frame, m"),
    "model_error.joint_damping": Field(
        "floats", None, _all_nonneg, help="viscous friction the model assumes, N m s/rad"
    ),
    "model_error.joint_coulomb": Field("floats", None, _all_nonneg, help="Coulomb friction the model assumes, N m"),
    "surface.kind": Field(
        "str",
        "circle",
        _one_of(*SURFACES),
        help="circle (the MJCF model's, in its plane); plane, sphere or cylinder (3-D, URDF robots)",
    ),
    "surface.centre": Field("vec2", None, help="circle centre (h, k), m (default: the model's)"),
    "surface.position": Field(
        "vec3", None, help="a point of the plane, the sphere's centre, or a point of the cylinder's axis, m"
    ),
    "surface.normal": Field("vec3", None, help="the plane's outward normal"),
    "surface.axis": Field("vec3", None, help="the cylinder's axis direction"),
    "surface.radius": Field("float", None, _positive, help="circle radius r, m (default: the model's)"),
    "surface.friction": Field("float", 0.0, _nonneg, help="tip-surface Coulomb friction coefficient"),
    "surface.stiffness_N_per_m": Field(
        "float", None, _positive, help="the surface as a spring of this stiffness, N/m; unset: rigid (world.contact)"
    ),
    "surface.damping_ratio": Field("float", 1.0, _positive, help="the spring's damping ratio (with a stiffness)"),
    "contact.cone": Field("str", "elliptic", _one_of(*CONES), help="MuJoCo's friction cone"),
    "contact.impratio": Field("float", 1.0, _at_least(1.0), help="friction rows' impedance over the normal's"),
    "contact.noslip_iterations": Field("int", 0, _nonneg, help="MuJoCo's no-slip post-solver iterations"),
    "contact.friction_damping_per_s": Field(
        "float", 100.0, _positive, help="the friction rows' reference damping b_f, 1/s: how fast friction stops the tip"
    ),
    "contact.impedance": Field(
        "float", None, _open_unit, help="the contact's impedance d; unset: the model's (0.99), 0.7 with friction"
    ),
    "simulation.physics_dt_s": Field("float", 1e-4, _at_most(1e-2), help="MuJoCo's step, s; contact needs < 10 ms"),
    "simulation.control_dt_s": Field("float", 1e-3, _at_most(1.0), help="control period, s"),
    "simulation.duration_s": Field("float", 10.0, _positive),
    "simulation.t_eval_s": Field("float", 1.0, _nonneg, help="start of the metrics window, s"),
    "simulation.max_joint_velocity_rad_s": Field("float", 50.0, _positive, help="divergence bound"),
    "simulation.record_every": Field("int", 1, _positive, help="record one control step in this many"),
    "simulation.contact_loss_limit_s": Field(
        "float", 0.2, _positive, help="this long out of contact in all is reported"
    ),
    "simulation.contact_loss_fails": Field("bool", False, help="and ends the run (status contact_lost)"),
    "simulation.loop": Field("str", "auto", _one_of(*LOOPS), help="auto: compiled kernels when both plugins have one"),
    "task.kind": Field("str", "surface", _one_of("surface", "free")),
    "task.start": Field("vec", None, required=True, help="start point, m: (x, y) for the planar arm, (x, y, z) in 3-D"),
    "task.end": Field("vec", None, required=True, help="end point, m"),
    "task.tf_s": Field("float", 10.0, _positive, help="time to go from start to end, s"),
    "task.elbow": Field("str", "up", _one_of("up", "down")),
    "task.orientation": Field(
        "str",
        "normal",
        _one_of("normal", "free"),
        help="3-D: the tool's z axis held "
        "along the inward normal, its x along the path (normal), or position only (free)",
    ),
    "task.q_guess": Field("floats", None, help="3-D: the inverse kinematics' first guess, rad (one per joint)"),
    "force.profile": Field("str", "paper", _one_of("paper", "constant", "table")),
    "force.value_N": Field("float", 20.0, _nonneg, help="the constant profile's force, N"),
    "force.table": Field("points", (), help="[[t_s, force_N], ...] for the table profile"),
    "sensors.force_sensor": Field("bool", True),
    "sensors.encoder_counts_per_rev": Field("numbers", None, _all_nonneg, help="one, or one per joint; 0 = exact"),
    "sensors.noise": Field("str", "uniform", _one_of(*NOISES), help="the noise keys are bounds or sigmas"),
    "sensors.position_noise_rad": Field("float", 0.0, _nonneg, help="noise bound (uniform) or sigma (gaussian), rad"),
    "sensors.force_noise_N": Field("float", 0.0, _nonneg, help="noise bound (uniform) or sigma (gaussian), N"),
    "sensors.force_bias_N": Field("float", 0.0, help="added to the measured force, N"),
    "sensors.force_bandwidth_hz": Field("float", 0.0, _nonneg, help="first-order low-pass, Hz; 0 = none"),
    "sensors.force_range_N": Field("float", None, _positive, help="the force saturates at +-range, N"),
    "sensors.force_resolution_N": Field("float", 0.0, _nonneg, help="quantization step, N; 0 = none"),
    "sensors.position_delay_steps": Field("int", 0, _nonneg, help="control periods late"),
    "sensors.force_delay_steps": Field("int", 0, _nonneg, help="control periods late"),
    "actuators.torque_limit_Nm": Field("numbers", None, _all_positive, help="saturation, one or per joint, N m"),
    "actuators.torque_resolution_Nm": Field("float", 0.0, _nonneg, help="quantization step, N m; 0 = none"),
    "actuators.bandwidth_hz": Field("float", 0.0, _nonneg, help="first-order lag of the torque, Hz; 0 = none"),
    "actuators.delay_steps": Field("int", 0, _nonneg, help="control periods between computing and applying"),
    "estimator.name": Field("str", None, required=True, help="an installed estimator"),
    "estimator.params": Field("table", {}, help="the estimator's Config fields"),
    "controller.name": Field("str", None, required=True, help="an installed controller"),
    "controller.params": Field("table", {}, help="the controller's Config fields"),
    "controller.force_source": Field("str", "sensor", _one_of(*FORCE_SOURCES)),
    "controller.normal_source": Field("str", "surface", _one_of(*NORMAL_SOURCES)),
    "outputs.figures": Field("bool", True),
    "outputs.csv": Field("bool", True),
}


def _is_number(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool)


def _coerce(kind: str, v: Any) -> tuple[Any, str]:
    """(value, "") or (None, what is wrong) for a raw TOML value."""
    if kind == "str":
        return (v, "") if isinstance(v, str) else (None, f"must be a string, got {_short(v)}")
    if kind == "bool":
        return (v, "") if isinstance(v, bool) else (None, f"must be true or false, got {_short(v)}")
    if kind == "int":
        if isinstance(v, int) and not isinstance(v, bool):
            return (v, "") if abs(v) < 2**63 else (None, f"must be a whole number below 2^63, got {v}")
        return None, f"must be a whole number, got {_short(v)}"
    if kind == "float":
        if not _is_number(v):
            return None, f"must be a number, got {_short(v)}"
        if not math.isfinite(v):
            return None, f"must be finite, got {v!r}"
        return (float(v), "") if abs(v) <= MAX_MAGNITUDE else (None, f"must be within +-{MAX_MAGNITUDE:g}, got {v!r}")
    if kind == "numbers":  # one number, or a list of them
        v = [v] if _is_number(v) else v
        kind = "floats"
    if kind in ("vec2", "vec3", "vec", "floats"):
        if not isinstance(v, list) or not all(_is_number(x) for x in v):
            return None, f"must be a list of numbers, got {_short(v)}"
        if not all(math.isfinite(x) for x in v):
            return None, f"must be finite numbers, got {_short(v)}"
        if not all(abs(x) <= MAX_MAGNITUDE for x in v):
            return None, f"every entry must be within +-{MAX_MAGNITUDE:g}"
        if kind == "vec2" and len(v) != 2:
            return None, f"must be 2 numbers [x, y], got {len(v)}"
        if kind == "vec3" and len(v) != 3:
            return None, f"must be 3 numbers [x, y, z], got {len(v)}"
        if kind == "vec" and len(v) not in (2, 3):
            return None, f"must be 2 numbers [x, y] or 3 [x, y, z], got {len(v)}"
        return tuple(float(x) for x in v), ""
    if kind == "points":
        ok = isinstance(v, list) and all(
            isinstance(p, list)
            and len(p) == 2
            and all(_is_number(x) and math.isfinite(x) and abs(x) <= MAX_MAGNITUDE for x in p)
            for p in v
        )
        if not ok:
            return None, f"must be a list of [t_s, force_N] pairs of finite numbers within +-{MAX_MAGNITUDE:g}"
        return tuple((float(a), float(b)) for a, b in v), ""
    if kind == "table":
        return (dict(v), "") if isinstance(v, dict) else (None, f"must be a table, got {_short(v)}")
    raise AssertionError(kind)


def _short(v: Any, limit: int = 60) -> str:
    """repr(v), cut to keep a message on one readable line."""
    r = repr(v)
    return r if len(r) <= limit else r[: limit - 3] + "..."


def _flatten(d: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict) and SCHEMA.get(key, Field("x")).kind != "table":
            out.update(_flatten(v, key + "."))
        else:
            out[key] = v
    return out


def _plugin_params_key(key: str) -> str | None:
    """'estimator.params' for 'estimator.params.Lambda', else None."""
    for table in ("estimator.params", "controller.params"):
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
    notes = [_drop_params_of_replaced_plugin(flat, kind, file_values) for kind in ("estimator", "controller")]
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
    params: dict[str, dict[str, Any]] = {"estimator.params": {}, "controller.params": {}}
    for key, (v, where) in flat.items():
        table = _plugin_params_key(key)
        if table is not None:
            params[table][key[len(table) + 1 :]] = (v, where)
            continue
        if key not in SCHEMA:
            shown = key if len(key) <= 80 else key[:77] + "..."
            raise InputError(f"{where}: {shown}: unknown key{_suggest(key)}")
        value, problem = _coerce(SCHEMA[key].kind, v)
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
