"""Every key of a scenario file: its kind, default, check and unit (``SCHEMA``), and the
reading of a raw TOML value as its kind (``coerce``). docs/reference.md lists the keys too."""

from __future__ import annotations

import math
import re
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from mjforce.engine.config import FORCE_PROJECTIONS, FORCE_SOURCES, LOOPS, NORMAL_SOURCES
from mjforce.instruments.sensors import NOISES
from mjforce.instruments.wrist import COMPENSATIONS
from mjforce.instruments.wrist import KINDS as WRIST_KINDS
from mjforce.world.contact import CONES, DEFAULT_IMPRATIO, MAX_FRICTION
from mjforce.world.elastic import ENCODER_SIDES
from mjforce.world.joint_friction import LAWS as JOINT_FRICTION_LAWS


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


def _friction(v: Any) -> str:
    if v < 0:
        return "must be >= 0"
    if v > MAX_FRICTION:
        return f"must be <= {MAX_FRICTION:g}: no pair of dry materials has much above 1.5, got {v:g}"
    return ""


def _one_of(*options: str) -> Callable[[Any], str]:
    def check(v: Any) -> str:
        return "" if v in options else f"must be one of {', '.join(map(repr, options))}"

    return check


def _extent(v: list[float]) -> str:
    if len(v) != 4 or not (v[0] < v[1] and v[2] < v[3]):
        return f"give [x_min, x_max, y_min, y_max] with min < max, got {list(v)}"
    return ""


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


SURFACES = ("circle", "plane", "sphere", "cylinder", "wave", "heightfield")
FORCE_PROFILES = ("paper", "constant", "table", "step", "chirp")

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
    # the truth's joint friction law (mjforce.world.joint_friction); the plugins' model stays Coulomb + viscous
    "model.joint_friction_law": Field(
        "str", "coulomb", _one_of(*JOINT_FRICTION_LAWS), help="the joints' friction law in the truth (lower case)"
    ),
    "model.joint_static_friction": Field(
        "numbers", None, _all_nonneg, help="stribeck, lugre: the static level Fs, N m (one, or per joint; 1.5 Fc)"
    ),
    "model.joint_stribeck_velocity_rad_s": Field(
        "numbers", None, _all_positive, help="stribeck, lugre: where Fs falls to Fc, rad/s (0.02)"
    ),
    "model.joint_bristle_stiffness": Field(
        "numbers", None, _all_positive, help="lugre: sigma0, N m/rad (Fs / 1e-4 rad)"
    ),
    "model.joint_bristle_damping": Field(
        "numbers", None, _all_nonneg, help="lugre: sigma1, N m s/rad (sqrt(sigma0 I): damping ratio 0.5)"
    ),
    "model.joint_presliding_elastic_ratio": Field(
        "numbers", None, help="lugre: the bristles' elastic share of g / sigma0 (0.7; 0: LuGre 1995)"
    ),
    "model.joint_sigmoid_amplitude": Field("numbers", None, _all_nonneg, help="sigmoid: phi1, N m (the Panda's)"),
    "model.joint_sigmoid_steepness_s_per_rad": Field(
        "numbers", None, _all_positive, help="sigmoid: phi2, s/rad (the Panda's)"
    ),
    "model.joint_sigmoid_offset_rad_s": Field("numbers", None, help="sigmoid: phi3, rad/s (the Panda's)"),
    # what a run must meet to count as meeting the targets (metrics.json's meets_targets)
    "targets.rms_force_error_N": Field("float", 2.0, _positive, help="RMS force error bound, N"),
    "targets.rms_position_error_m": Field("float", 1e-3, _positive, help="RMS position error bound, m"),
    "targets.contact_lost_s": Field("float", 0.0, _nonneg, help="time out of contact allowed after 0.1 s, s"),
    "targets.impact_peak_force_N": Field(
        "float", None, _positive, help="a whole task's impact peak bound, N (default: 1.5 x the largest desired force)"
    ),
    "targets.settle_time_s": Field("float", 0.2, _positive, help="a whole task's settling bound after first touch, s"),
    "targets.rms_normal_used_error_deg": Field(
        "float",
        2.0,
        _positive,
        help="a whole task's RMS bound on the angle between the normal used and the true one, deg",
    ),
    "targets.contact_losses": Field("int", 0, _nonneg, help="a whole task's contact losses allowed after first touch"),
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
        help="circle (the MJCF model's, in its plane); plane, sphere or cylinder (3-D, URDF robots); wave (the "
        "planar arm's plane, or 3-D) or heightfield (3-D): freeform, unknown to the plan (docs/surfaces.md)",
    ),
    "surface.level_m": Field("float", None, help="wave: its mean height (y in the arm's plane, z in 3-D), m"),
    "surface.amplitude_m": Field("float", None, _nonneg, help="wave: its amplitude, m"),
    "surface.wavelength_m": Field("float", None, _positive, help="wave: its wavelength along x, m"),
    "surface.phase_rad": Field("float", 0.0, help="wave: h = level + A sin(2 pi x / wavelength + phase)"),
    "surface.file": Field(
        "str",
        None,
        help="heightfield: a .npy 2-D array of heights, m (rows along y, columns along x), relative to the scenario",
    ),
    "surface.extent_m": Field(
        "floats", None, _extent, help="heightfield: [x_min, x_max, y_min, y_max] the grid spans, m"
    ),
    "surface.base_m": Field("float", 0.0, help="heightfield: the height (z) of zero, m"),
    "surface.centre": Field("vec2", None, help="circle centre (h, k), m (default: the model's)"),
    "surface.position": Field(
        "vec3", None, help="a point of the plane, the sphere's centre, or a point of the cylinder's axis, m"
    ),
    "surface.normal": Field("vec3", None, help="the plane's outward normal"),
    "surface.axis": Field("vec3", None, help="the cylinder's axis direction"),
    "surface.radius": Field("float", None, _positive, help="circle radius r, m (default: the model's)"),
    "surface.friction": Field("float", 0.0, _friction, help="tip-surface Coulomb friction coefficient"),
    "surface.stiffness_N_per_m": Field(
        "float", None, _positive, help="the surface as a spring of this stiffness, N/m; unset: rigid (world.contact)"
    ),
    "surface.damping_ratio": Field("float", 1.0, _positive, help="the spring's damping ratio (with a stiffness)"),
    "contact.cone": Field("str", "elliptic", _one_of(*CONES), help="MuJoCo's friction cone"),
    "contact.impratio": Field(
        "float",
        DEFAULT_IMPRATIO,
        _at_least(1.0),
        help="the rigid normal row's regulariser over the friction rows': divides the creep below the cone",
    ),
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
    "task.approach_m": Field(
        "float",
        None,
        _positive,
        help="start this far off the nominal surface along its "
        "normal, approach, make contact, slide, retract (docs/surfaces.md); unset: start in contact",
    ),
    "task.approach_speed_m_s": Field("float", 0.02, _positive, help="the approach's and the retract's speed, m/s"),
    "task.retract_m": Field(
        "float", None, _positive, help="how far the tool leaves the surface at the end, m (default: task.approach_m)"
    ),
    "task.contact_threshold_N": Field(
        "float", 2.0, _positive, help="contact is detected when the force the controller uses exceeds this, N"
    ),
    "task.force_ramp_s": Field("float", 0.1, _positive, help="the desired force ramps up over this after contact, s"),
    "force.profile": Field("str", "paper", _one_of(*FORCE_PROFILES)),
    "force.value_N": Field("float", 20.0, _nonneg, help="the constant force; the step's and chirp's base, N"),
    "force.table": Field("points", (), help="[[t_s, force_N], ...] for the table profile"),
    "force.step_N": Field("float", 10.0, help="the step profile's size, N (value_N, then value_N + step_N)"),
    "force.step_at_s": Field("float", 2.0, _positive, help="when the step comes, s (task time)"),
    "force.chirp_amplitude_N": Field("float", 2.0, _positive, help="the chirp's amplitude about value_N, N"),
    "force.chirp_f0_Hz": Field("float", 0.5, _positive, help="the chirp's first frequency, Hz"),
    "force.chirp_f1_Hz": Field("float", 50.0, _positive, help="the chirp's last frequency, Hz (exponential sweep)"),
    "force.chirp_start_s": Field("float", 1.0, _nonneg, help="when the chirp starts, s (task time)"),
    "force.chirp_duration_s": Field("float", 8.0, _positive, help="how long the chirp sweeps, s"),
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
    "sensors.force_kind": Field(
        "str",
        "contact",
        _one_of(*WRIST_KINDS),
        help="contact: MuJoCo's normal force at the contact; wrist: a six-axis sensor between the tool link and "
        "the tool (mjforce.instruments.wrist)",
    ),
    "sensors.tool_mass_kg": Field("float", 0.0, _nonneg, help="the tool's mass, kg (wrist)"),
    "sensors.tool_com_m": Field("vec3", (0.0, 0.0, 0.0), help="the tool's centre of mass, tool link's frame, m"),
    "sensors.tool_inertia_kg_m2": Field(
        "vec3",
        None,
        _all_nonneg,
        help="the tool's principal moments about its centre of mass, kg m^2 (default: a solid sphere of 3 cm)",
    ),
    "sensors.force_bias_drift_N_per_sqrt_s": Field(
        "float", 0.0, _nonneg, help="each force axis's bias random walk, N/sqrt(s)"
    ),
    "sensors.force_thermal_drift_N": Field("float", 0.0, help="the warm-up drift along the sensor's z, N"),
    "sensors.force_thermal_time_s": Field("float", 600.0, _positive, help="its time constant, s"),
    "sensors.force_sample_rate_hz": Field("float", 0.0, _nonneg, help="the wrist sensor's rate, Hz; 0 = every step"),
    "sensors.tool_compensation": Field(
        "str", "identified", _one_of(*COMPENSATIONS), help="identified at rest, or given (with the errors below)"
    ),
    "sensors.tool_mass_error_kg": Field("float", 0.0, help="the given tool mass's error, kg"),
    "actuators.torque_limit_Nm": Field("numbers", None, _all_positive, help="saturation, one or per joint, N m"),
    "actuators.torque_resolution_Nm": Field("float", 0.0, _nonneg, help="quantization step, N m; 0 = none"),
    "actuators.bandwidth_hz": Field("float", 0.0, _nonneg, help="first-order lag of the torque, Hz; 0 = none"),
    "actuators.delay_steps": Field("int", 0, _nonneg, help="control periods between computing and applying"),
    "actuators.known_delay_steps": Field(
        "int", 0, _nonneg, help="the delay the estimators are told of (the torque commanded this many periods back)"
    ),
    "actuators.joint_stiffness_Nm_per_rad": Field(
        "numbers", None, _all_positive, help="each joint's spring between motor and link, N m/rad; unset = rigid"
    ),
    "actuators.joint_damping_Nms_per_rad": Field(
        "numbers", None, _all_nonneg, help="that spring's damping, N m s/rad; unset = none, or from the ratio"
    ),
    "actuators.joint_damping_ratio": Field(
        "numbers", None, _all_nonneg, help="or that damping as a ratio of the motor's mode, D = 2 zeta sqrt(K J)"
    ),
    "actuators.rotor_inertia_kg_m2": Field(
        "numbers", None, _all_positive, help="each motor's rotor inertia through its gear (link side), kg m^2"
    ),
    "actuators.encoder_side": Field(
        "str", "motor", _one_of(*ENCODER_SIDES), help="where the encoders read an elastic joint: link or motor"
    ),
    "estimator.name": Field("str", None, required=True, help="an installed estimator"),
    "estimator.params": Field("table", {}, help="the estimator's Config fields"),
    "observer.name": Field("str", None, help="an installed estimator run after the first, given its velocity"),
    "observer.params": Field("table", {}, help="the observer's Config fields"),
    "controller.name": Field("str", None, required=True, help="an installed controller"),
    "controller.params": Field("table", {}, help="the controller's Config fields"),
    "controller.force_source": Field("str", "sensor", _one_of(*FORCE_SOURCES)),
    "controller.normal_source": Field(
        "str",
        "surface",
        _one_of(*NORMAL_SOURCES),
        help="surface (the plan's), estimator, observer, none; force, motion or "
        "fused: a normal estimator (docs/surfaces.md)",
    ),
    "controller.normal_bandwidth_hz": Field("float", 10.0, _positive, help="the normal estimators' low-pass, Hz"),
    "controller.normal_speed_m_s": Field(
        "float", 2e-3, _positive, help="the normal estimators trust the tip's direction of motion above this speed, m/s"
    ),
    "controller.force_projection": Field(
        "str",
        "norm",
        _one_of(*FORCE_PROJECTIONS),
        help="an estimated force as the controller gets it: its norm (eq. 19) or its part along the normal used",
    ),
    "outputs.figures": Field("bool", True, help="the run's figures (figures/*.png)"),
    "outputs.csv": Field("bool", False, help="timeseries.csv beside timeseries.parquet (the same columns as text)"),
}


def _is_number(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool)


def coerce(kind: str, v: Any) -> tuple[Any, str]:
    """(value, "") or (None, what is wrong) for a raw TOML value."""
    if kind == "str":
        return (v, "") if isinstance(v, str) else (None, f"must be a string, got {short(v)}")
    if kind == "bool":
        return (v, "") if isinstance(v, bool) else (None, f"must be true or false, got {short(v)}")
    if kind == "int":
        if isinstance(v, int) and not isinstance(v, bool):
            return (v, "") if abs(v) < 2**63 else (None, f"must be a whole number below 2^63, got {v}")
        return None, f"must be a whole number, got {short(v)}"
    if kind == "float":
        if not _is_number(v):
            return None, f"must be a number, got {short(v)}"
        if not math.isfinite(v):
            return None, f"must be finite, got {v!r}"
        return (float(v), "") if abs(v) <= MAX_MAGNITUDE else (None, f"must be within +-{MAX_MAGNITUDE:g}, got {v!r}")
    if kind == "numbers":  # one number, or a list of them
        v = [v] if _is_number(v) else v
        kind = "floats"
    if kind in ("vec2", "vec3", "vec", "floats"):
        if not isinstance(v, list) or not all(_is_number(x) for x in v):
            return None, f"must be a list of numbers, got {short(v)}"
        if not all(math.isfinite(x) for x in v):
            return None, f"must be finite numbers, got {short(v)}"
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
        return (dict(v), "") if isinstance(v, dict) else (None, f"must be a table, got {short(v)}")
    raise AssertionError(kind)


def short(v: Any, limit: int = 60) -> str:
    """repr(v), cut to keep a message on one readable line."""
    r = repr(v)
    return r if len(r) <= limit else r[: limit - 3] + "..."
