"""Studies: one scenario swept over grids, random samples and seeds (``mjforce sweep``).

A study file (TOML) names a scenario (built-in or file), fixed overrides, and
axes (dotted scenario keys with their values):

    description = "GPI: observer pole against control rate"
    scenario = "paper-gpi"
    [set]
    "simulation.duration_s" = 10.0
    [axes]
    "estimator.params.Lambda" = { logspace = [10, 200, 9] }
    "simulation.control_dt_s" = [1e-4, 5e-4, 1e-3]
    [combine]
    mode = "grid"        # or "zip"
    seeds = 1            # every point with seeds 0 .. seeds-1
    samples = 0          # > 0: that many random points instead of the grid
    sample_seed = 0

Every point is an ordinary scenario (``Scenario`` with the overrides), checked
like one before anything runs. ``measure = "friction-law"`` (``MEASURES``) measures each
point's friction law in open-loop rigs instead of running it (``mjforce.study.friction_law``:
the built-in study ``friction-law``); no ``theory`` then. Problems are ``InputError`` naming the file,
the key and, for an axis, the value.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from mjforce.errors import InputError, did_you_mean
from mjforce.scenario.scenario import PLUGIN_TABLES, Scenario, built_in_names, built_ins, read_toml, resolve_file
from mjforce.scenario.schema import SCHEMA

_BUILT_IN = "mjforce.study.built_in"
_TOP = {"description", "scenario", "set", "axes", "combine", "theory", "points", "measure"}
#: what a study does with each point: run it (the closed loop), or measure its truth's friction law
#: (mjforce.study.friction_law: open-loop rigs, no estimator or controller)
MEASURES = ("run", "friction-law")
#: the axis a list of scenarios makes (scenario = ["a", "b"]): its values are the names
SCENARIO_AXIS = "scenario"
#: what a study's ``theory`` key can draw on its maps (mjforce.study.theories), and the axis each needs
THEORY_AXES = {
    "gpi-stability": "estimator.params.Lambda",
    "contact-lift": "surface.friction",
    "model-error": None,
    "surface-error": None,
    "stiffness": "surface.stiffness_N_per_m",
    "normal-lag": "surface.amplitude_m",
    "force-loop": "surface.stiffness_N_per_m",
    "elastic-joint": "actuators.joint_stiffness_Nm_per_rad",
}
THEORIES = tuple(THEORY_AXES)
_COMBINE = {"mode": "grid", "seeds": 1, "samples": 0, "sample_seed": 0}


@dataclass(frozen=True)
class Axis:
    key: str
    values: tuple[Any, ...]
    kind: str = "list"  #: "list" (samples pick a listed value), "linspace" (uniform), "logspace" (log-uniform)


@dataclass(frozen=True)
class Point:
    """One run of a study: its index, axis values and seed, and the scenario it makes."""

    index: int
    values: dict[str, Any]
    seed: int
    scenario: Scenario = field(repr=False)

    @property
    def name(self) -> str:
        return f"point-{self.index:04d}"


@dataclass(frozen=True)
class Study:
    source: Path
    description: str
    scenario: str | list[str]
    fixed: dict[str, Any]
    axes: tuple[Axis, ...]
    mode: str
    seeds: int
    samples: int
    sample_seed: int
    points: tuple[Point, ...]
    theory: str | None = None
    measure: str = "run"

    def resolved(self) -> dict[str, Any]:
        """The study as run: every point listed (study.toml in the study folder)."""
        return {
            "description": self.description,
            "scenario": (
                [locate(self.source, n) for n in self.scenario]
                if isinstance(self.scenario, list)
                else locate(self.source, self.scenario)
            ),
            "set": self.fixed,
            "axes": {a.key: list(a.values) for a in self.axes if a.key != SCENARIO_AXIS},
            "combine": {
                "mode": self.mode,
                "seeds": self.seeds,
                "samples": self.samples,
                "sample_seed": self.sample_seed,
            },
            **({"theory": self.theory} if self.theory else {}),
            **({"measure": self.measure} if self.measure != "run" else {}),
            "points": [{"index": p.index, "seed": p.seed, **p.values} for p in self.points],
        }


def built_in_studies() -> list[str]:
    return built_ins(_BUILT_IN)


def resolve(name_or_path: str) -> Path:
    """A built-in study name or a .toml path -> the file."""
    return resolve_file(name_or_path, _BUILT_IN, "study")


def _literal(v: Any) -> str:
    """A value as a TOML literal, for an override (numpy's scalars and arrays as Python's)."""
    if isinstance(v, np.generic | np.ndarray):
        v = v.tolist()
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_literal(x) for x in v) + "]"
    if isinstance(v, dict):  # an inline table: a plugin's whole params, say
        return "{" + ", ".join(f"{_literal(str(k))} = {_literal(x)}" for k, x in v.items()) + "}"
    if isinstance(v, float):
        return repr(float(v)) if math.isfinite(v) else ("nan" if math.isnan(v) else ("inf" if v > 0 else "-inf"))
    return repr(v)


def _axis(path: Path, key: str, spec: Any) -> Axis:
    where = f"{path}: axes.{key}"
    if isinstance(spec, list):
        if not spec:
            raise InputError(f"{where}: the list of values is empty")
        return Axis(key, tuple(spec))
    if isinstance(spec, dict) and len(spec) == 1 and next(iter(spec)) in ("linspace", "logspace"):
        kind, args = next(iter(spec.items()))
        ok = (
            isinstance(args, list)
            and len(args) == 3
            and all(isinstance(x, int | float) and not isinstance(x, bool) for x in args)
        )
        if not ok or not isinstance(args[2], int) or args[2] < 1:
            raise InputError(f"{where}: {kind} must be [lo, hi, n] with n a whole number >= 1, got {args!r}")
        lo, hi, n = args
        if kind == "logspace":
            if lo <= 0 or hi <= 0:
                raise InputError(f"{where}: logspace needs lo and hi > 0, got {args!r}")
            vals = np.geomspace(lo, hi, n)
        else:
            vals = np.linspace(lo, hi, n)
        return Axis(key, tuple(float(v) for v in vals), kind)
    if isinstance(spec, dict):  # an unquoted dotted key: TOML made it nested tables
        dotted, inner = key, spec
        while isinstance(inner, dict) and len(inner) == 1:
            name, inner = next(iter(inner.items()))
            dotted += f".{name}"
        raise InputError(
            f"{where}: a table, not a list: a dotted key under [axes] must be quoted, "
            f'"{dotted}" = [...] (unquoted, TOML reads {key} as a table)'
        )
    raise InputError(
        f"{where}: must be a list of values or {{ linspace = [lo, hi, n] }} / {{ logspace = [lo, hi, n] }}"
    )


def locate(study: Path, name: str) -> str:
    """A scenario a study names: a built-in name, or a file, found beside the study first (as an
    absolute path, so that the study as run names it from anywhere)."""
    if name not in built_in_names() and not Path(name).is_absolute():
        beside = study.parent / name
        return str(beside.resolve()) if beside.exists() else name
    return name


def _combinations(axes: tuple[Axis, ...], comb: dict[str, Any]) -> list[tuple[Any, ...]]:
    """The axes' value combinations: ``samples`` random draws (log-uniform on a logspace axis,
    uniform on a linspace one, one of a list's values), else zipped or the full grid."""
    if comb["samples"] > 0:
        rng = np.random.default_rng(comb["sample_seed"])
        combos = []
        for _ in range(comb["samples"]):
            row = []
            for a in axes:
                if a.kind == "logspace":
                    lo, hi = math.log(a.values[0]), math.log(a.values[-1])
                    row.append(float(np.exp(rng.uniform(min(lo, hi), max(lo, hi)))))
                elif a.kind == "linspace":
                    row.append(float(rng.uniform(min(a.values), max(a.values))))
                else:  # a list: one of its values (a control period must stay a multiple, say)
                    row.append(a.values[int(rng.integers(len(a.values)))])
            combos.append(tuple(row))
        return combos
    if comb["mode"] == "zip":
        return list(zip(*(a.values for a in axes), strict=True))
    return list(itertools.product(*(a.values for a in axes)))


def _listed_points(path: Path, listed: Any, axes: tuple[Axis, ...]) -> list[tuple[tuple[Any, ...], int]]:
    """The [[points]] of a saved study (``mjforce.study.sweeps.write_study``), as (axis values, seed):
    they, not a new draw from the axes, are the points, so a sampled study runs again as it ran."""
    keys = [a.key for a in axes]
    if not isinstance(listed, list) or not all(isinstance(p, dict) for p in listed):
        raise InputError(f"{path}: points: must be an array of tables ([[points]])")
    specs = []
    for i, p in enumerate(listed):
        if set(p) != {"index", "seed", *keys}:
            raise InputError(f"{path}: points[{i}]: needs index, seed and the axes' keys ({', '.join(keys)})")
        seed = p["seed"]
        if p["index"] != i or isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise InputError(f"{path}: points[{i}]: index must be {i} and seed a whole number >= 0")
        specs.append((tuple(p[k] for k in keys), seed))
    return specs


def load(name_or_path: str) -> Study:
    """Read and check a study and every point's scenario; InputError on the first problem."""
    from mjforce.scenario import scenario as scenarios
    from mjforce.scenario.build import build

    path = resolve(name_or_path)
    raw = read_toml(path)
    for key in raw:
        if key not in _TOP:
            raise InputError(f"{path}: {key}: unknown key (a study has {', '.join(sorted(_TOP))})")
    given = raw.get("scenario")
    listed = isinstance(given, list)
    names = given if listed else [given]
    if not names or not all(isinstance(n, str) and n for n in names):
        raise InputError(f"{path}: scenario: missing (a built-in name or a scenario file, or a list of them)")
    if len(set(names)) != len(names):
        raise InputError(f"{path}: scenario: names a scenario twice")

    fixed = raw.get("set", {})
    axes_raw = raw.get("axes", {})
    comb = {**_COMBINE, **raw.get("combine", {})}
    for table, value in (("set", fixed), ("axes", axes_raw), ("combine", raw.get("combine", {}))):
        if not isinstance(value, dict):
            raise InputError(f"{path}: {table}: must be a table")
    for key in comb:
        if key not in _COMBINE:
            raise InputError(f"{path}: combine.{key}: unknown key (known: {', '.join(_COMBINE)})")
    if comb["mode"] not in ("grid", "zip"):
        raise InputError(f"{path}: combine.mode: must be 'grid' or 'zip', got {comb['mode']!r}")
    for key in ("seeds", "samples", "sample_seed"):
        v = comb[key]
        if isinstance(v, bool) or not isinstance(v, int) or v < (1 if key == "seeds" else 0):
            raise InputError(
                f"{path}: combine.{key}: must be a whole number >= {1 if key == 'seeds' else 0}, got {v!r}"
            )
    if SCENARIO_AXIS in axes_raw:
        raise InputError(f"{path}: axes.{SCENARIO_AXIS}: give several scenarios as the list scenario = [...]")
    axes = tuple(_axis(path, k, v) for k, v in axes_raw.items())
    if listed:  # several scenarios: the first axis
        axes = (Axis(SCENARIO_AXIS, tuple(names)), *axes)
    measure = raw.get("measure", "run")
    if measure not in MEASURES:
        raise InputError(f"{path}: measure: must be one of {', '.join(map(repr, MEASURES))}, got {measure!r}")
    theory = raw.get("theory")
    if theory is not None and measure != "run":
        raise InputError(f"{path}: theory: a study that measures {measure!r} runs no loop for a theory to predict")
    if theory is not None and theory not in THEORIES:
        raise InputError(f"{path}: theory: must be one of {', '.join(map(repr, THEORIES))}, got {theory!r}")
    needs = THEORY_AXES.get(theory) if theory is not None else None
    for key in axes_raw:  # a misspelt axis first, before what the theory misses for want of it
        if key not in SCHEMA and not any(key.startswith(t + ".") for t in PLUGIN_TABLES):
            hint = did_you_mean(key, list(SCHEMA))
            raise InputError(f"{path}: axes.{key}: unknown key{hint}")
    if needs is not None and needs not in axes_raw:
        raise InputError(f"{path}: theory: {theory!r} draws its prediction along {needs}: needs that axis")
    if comb["mode"] == "zip" and len({len(a.values) for a in axes}) > 1:
        lengths = ", ".join(f"{a.key}: {len(a.values)}" for a in axes)
        raise InputError(f"{path}: combine.mode: 'zip' needs axes of one length, got {lengths}")
    if "points" in raw:  # a study folder's study.toml: its points as they ran
        specs = _listed_points(path, raw["points"], axes)
    else:
        specs = [(combo, seed) for combo in _combinations(axes, comb) for seed in range(comb["seeds"])]
    base = [f"{k}={_literal(v)}" for k, v in fixed.items()]
    points = []
    for combo, seed in specs:
        values = {a.key: v for a, v in zip(axes, combo, strict=True)}
        keys = {k: v for k, v in values.items() if k != SCENARIO_AXIS}
        overrides = [*base, *(f"{k}={_literal(v)}" for k, v in keys.items()), f"seed={seed}"]
        origin = f"{path}: point {len(points)}"  # what the point's warnings blame: the study, not --set
        try:
            sc = scenarios.load(locate(path, values.get(SCENARIO_AXIS, names[0])), overrides, origin)
            build(sc)  # the model and the plugins' parameters, checked like a run's
        except InputError as e:
            axis = next((k for k in values if k in str(e)), None)
            at = f"axes.{axis} = {values[axis]!r}: " if axis else ""
            raise InputError(f"{path}: {at}{str(e).replace(f'{origin}: ', '')}") from None
        points.append(Point(len(points), values, seed, sc))
    if not points:
        raise InputError(f"{path}: axes: the study has no points")
    if theory == "gpi-stability":
        for pt in points[:1]:
            est, ctrl = pt.scenario["estimator.name"], pt.scenario["controller.name"]
            if (est, ctrl) != ("gpi", "hybrid"):
                raise InputError(
                    f"{path}: theory: 'gpi-stability' is the gpi observer with the hybrid law, not {est} with {ctrl}"
                )
    return Study(path, str(raw.get("description", "")), given, fixed, axes, comb["mode"], comb["seeds"],
                 comb["samples"], comb["sample_seed"], tuple(points), theory, measure)  # fmt: skip
